"""Train a scene reader: render labelled scenes (the fingers' poses from a demonstration set), train
the policy's image backbone with a regression head on them, score it on held-out scenes, save the
backbone for the policy's encoder to start from (DemoConfig.encoder_init).

    result = train_reader(task_spec("cap_twist"), demos, Path("reader.pt"), ReaderConfig(), PolicyConfig(...))
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
import torch

from tilde_policy.config.configuration_models import PolicyConfig
from tilde_policy.config.configuration_reader import ReaderConfig
from tilde_policy.data.augment import center_crop
from tilde_policy.models.encoder import ObsEncoder, image_backbone
from tilde_policy.reader.labels import labeller_for
from tilde_policy.reader.modeling_reader import SceneReader
from tilde_policy.reader.scenes import render_scenes
from tilde_policy.train import cosine_with_warmup
from tilde_sdk.dataset.replay_buffer import ReplayBuffer
from tilde_sdk.world.tasks.registry import TaskSpec

F64 = npt.NDArray[np.float64]
TEST_SEED_OFFSET = 1_000_003  # held-out scenes: another stream of resets
ENCODER_FIELDS = ("encoder_width", "pool", "num_keypoints", "encoder_stem", "image_size")


@dataclass(frozen=True)
class ReaderResult:
    path: Path  # {"backbone": state dict, "encoder": ENCODER_FIELDS, "labels", "test_rmse", "config"}
    labels: tuple[str, ...]
    test_rmse: tuple[float, ...]  # per label, in its own units, on held-out scenes
    render_s: float
    train_s: float


def demo_poses(demos: Path) -> F64:
    """Every recorded joint state (mm) of a replay buffer: the fingers' poses scenes are drawn with."""
    return np.asarray(ReplayBuffer(demos)["state"][:], dtype=np.float64)


def _batch(frames: torch.Tensor, idx: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    x = frames[idx].permute(0, 3, 1, 2).float().div_(255.0)
    return center_crop(x, size)


def _rmse(model: SceneReader, frames: torch.Tensor, labels: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    model.eval()
    with torch.no_grad():
        pred = torch.cat(
            [
                model(_batch(frames, torch.arange(k, min(k + 256, len(frames))), size))
                for k in range(0, len(frames), 256)
            ]
        )
    model.train()
    return (pred - labels).pow(2).mean(0).sqrt()


def train_reader(
    spec: TaskSpec,
    demos: Path,
    out: Path,
    cfg: ReaderConfig,
    policy: PolicyConfig,
    frames: tuple[int, int],
    log: Callable[[str], None] = print,
) -> ReaderResult:
    """Render, train, score and save (at `out`) a reader of `spec`'s task for `policy`'s backbone."""
    poses = demo_poses(demos)
    t = time.perf_counter()
    x, y = render_scenes(spec, cfg.n_scenes, cfg.seed, poses, frames, cfg)
    xt, yt = render_scenes(spec, cfg.n_test, cfg.seed + TEST_SEED_OFFSET, poses, frames, cfg)
    render_s = time.perf_counter() - t
    label = labeller_for(spec.task(None))
    torch.manual_seed(cfg.seed)
    model = SceneReader(image_backbone(policy), y.shape[1], cfg.hidden)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    warmup = max(1, cfg.steps // 20)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: cosine_with_warmup(s, warmup, cfg.steps))
    frames_t, labels_t = torch.from_numpy(x), torch.from_numpy(y / label.scale)
    gen = torch.Generator().manual_seed(cfg.seed)
    t = time.perf_counter()
    for step in range(cfg.steps):
        idx = torch.randint(len(frames_t), (min(cfg.batch_size, len(frames_t)),), generator=gen)
        loss = (model(_batch(frames_t, idx, policy.image_size)) - labels_t[idx]).pow(2).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        if not math.isfinite(loss.item()):
            raise FloatingPointError(f"scene reader: loss {float(loss)} at step {step}")
        if (step + 1) % max(1, cfg.steps // 5) == 0:
            log(f"  reader step {step + 1}/{cfg.steps}: loss {loss.item():.4f}")
    train_s = time.perf_counter() - t
    rmse = tuple(
        float(r) * label.scale
        for r in _rmse(model, torch.from_numpy(xt), torch.from_numpy(yt / label.scale), policy.image_size)
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    encoder = {f: getattr(policy, f) for f in ENCODER_FIELDS}
    torch.save(
        {
            "backbone": model.backbone.state_dict(),
            "encoder": encoder,
            "labels": label.names,
            "test_rmse": rmse,
            "config": asdict(cfg),
            "frames": frames,
        },
        out,
    )
    read = ", ".join(f"{n} rmse {r:.2f}" for n, r in zip(label.names, rmse, strict=True))
    log(f"  reader: {read} on {cfg.n_test} held-out scenes ({render_s:.0f} s rendering, {train_s:.0f} s training)")
    return ReaderResult(out, label.names, rmse, render_s, train_s)


def load_reader_backbone(path: Path, policy: PolicyConfig) -> dict[str, torch.Tensor]:
    """The saved backbone's state dict, after checking it was trained for `policy`'s backbone and crop."""
    saved = torch.load(path, map_location="cpu", weights_only=False)
    want = {f: getattr(policy, f) for f in ENCODER_FIELDS}
    got = saved["encoder"]  # pickled as saved: tuples stay tuples
    if got != want:
        raise ValueError(f"reader {path} was trained for the encoder {got}, the policy has {want}")
    state: dict[str, torch.Tensor] = saved["backbone"]
    return state


def start_from_reader(policy: torch.nn.Module, path: Path, config: PolicyConfig, freeze: bool) -> None:
    """Every camera's backbone of `policy` (its ObsEncoder at .encoder) from the reader at `path`;
    `freeze` keeps them as read (no gradient: the policy's loss on tens of scenes does not unlearn it)."""
    state = load_reader_backbone(path, config)
    encoder = getattr(policy, "encoder", None)
    if not isinstance(encoder, ObsEncoder) or len(encoder.backbones) == 0:
        raise ValueError("start_from_reader: the policy has no camera backbone to start from a reader")
    for backbone in encoder.backbones.values():
        backbone.load_state_dict(state)
        for p in backbone.parameters():
            p.requires_grad_(not freeze)
