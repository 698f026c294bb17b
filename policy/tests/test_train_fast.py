"""The training fast path (TrainConfig.fast: fused AdamW, foreach EMA, channels-last encoder, full
batches, bf16 autocast where native) trains what the plain path trains, and resumes exactly."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import torch
from torch.utils.data import Dataset

from tilde_policy.checkpoint import checkpoint_dir_for, resolve_checkpoint
from tilde_policy.config.configuration_models import DiffusionConfig
from tilde_policy.config.configuration_train import TrainConfig
from tilde_policy.models import DiffusionPolicy
from tilde_policy.train import bf16_native, fast_autocast, full_batches, make_optimizer, train

torch.set_num_threads(1)
CFG = DiffusionConfig(
    cameras=("wrist",), image_size=(16, 16), n_obs_steps=1, horizon=8, n_action_steps=4, encoder_width=8,
    num_keypoints=4, encoder_stem="small", down_dims=(16, 32), step_embed_dim=16, n_groups=4, prediction_type="sample",
)  # fmt: skip


class Images(Dataset[dict[str, Any]]):
    """The action chunk is the image's mean colour spread over the joints (learnable from the image)."""

    def __init__(self, n: int = 32) -> None:
        g = torch.Generator().manual_seed(0)
        self.img = torch.rand(n, 1, 3, 16, 16, generator=g)
        self.state = torch.rand(n, 1, 12, generator=g) * 2 - 1
        colour = self.img.mean(dim=(1, 3, 4)) * 2 - 1  # (n, 3)
        self.action = colour.repeat(1, 4)[:, None, :].expand(n, 8, 12).clone()

    def __len__(self) -> int:
        return len(self.img)

    def __getitem__(self, i: int) -> dict[str, Any]:
        return {"obs": {"state": self.state[i], "img_wrist": self.img[i]}, "action": self.action[i]}


def _run(
    out: Path, fast: bool, steps: int = 40, resume: Path | None = None, n: int = 32, **kw: Any
) -> tuple[DiffusionPolicy, list[float]]:
    torch.manual_seed(0)
    policy = DiffusionPolicy(CFG)
    settings: dict[str, Any] = {"checkpoint_every": 1000, **kw}
    cfg = TrainConfig(steps=steps, batch_size=8, lr=1e-3, warmup_steps=2, log_every=1, out_dir=str(out), fast=fast,
                      **settings)  # fmt: skip
    result = train(policy, Images(n), cfg, policy_type="dp", resume_from=resume, progress=False)
    return policy, [loss for _, loss in result.train_losses]


def _ema(run: Path) -> dict[str, torch.Tensor]:
    from safetensors.torch import load_file

    return dict(load_file(str(resolve_checkpoint(run) / "ema_model.safetensors")))


def test_fast_path_trains_as_the_plain_path(tmp_path: Path) -> None:
    (_, lp), (fast, lf) = _run(tmp_path / "plain", False), _run(tmp_path / "fast", True)
    assert lf[-1] < 0.5 * lf[0], lf  # it learns
    # the same trajectory, rounding aside (bf16 where native: ~3 digits): the first step agrees to 1 %
    # (measured 0.25 % with bf16, 1e-6 without), the end within noise
    assert abs(lf[0] - lp[0]) < 1e-2 * lp[0], (lf[0], lp[0])
    assert abs(sum(lf[-10:]) - sum(lp[-10:])) < 0.15 * sum(lp[-10:]), (lf[-10:], lp[-10:])
    # the EMA copies (foreach on the fast path) agree too: their gap is small beside how far they moved
    ema = {k: _ema(tmp_path / k) for k in ("plain", "fast")}
    torch.manual_seed(0)
    init = DiffusionPolicy(CFG).state_dict()
    moved = sum(float((ema["plain"][k] - init[k]).norm()) for k in init)
    gap = sum(float((ema["fast"][k] - ema["plain"][k]).norm()) for k in init)
    assert gap < 0.35 * moved, (gap, moved)
    # fast: the fused optimiser, bf16 autocast where native
    opt = make_optimizer(fast, TrainConfig(steps=1, fast=True))
    assert opt.defaults["fused"] is True
    native = bf16_native(torch.device("cpu"))
    assert fast_autocast(TrainConfig(steps=1, fast=True), torch.device("cpu")) == ("cpu" if native else None)
    assert fast_autocast(TrainConfig(steps=1), torch.device("cpu")) is None


def test_fast_path_resumes_exactly(tmp_path: Path) -> None:
    # 30 samples: 4 batches of 8 per epoch, the last filled up; the resume is mid-epoch 2
    straight, _ = _run(tmp_path / "straight", True, steps=10, n=30)
    _run(tmp_path / "first", True, steps=10, checkpoint_every=6, n=30)
    resumed, _ = _run(tmp_path / "resumed", True, steps=10, resume=checkpoint_dir_for(tmp_path / "first", 6), n=30)
    for (k, a), b in zip(straight.state_dict().items(), resumed.state_dict().values(), strict=True):
        assert torch.equal(a, b), k


def test_the_fast_path_fills_every_batch() -> None:
    assert full_batches(range(10), 4) == [*range(10), 0, 1]  # the epoch's first samples again
    assert full_batches([5, 3, 9], 8) == [5, 3, 9, 5, 3, 9, 5, 3]  # a dataset smaller than a batch
    assert full_batches(range(8), 4) == list(range(8)) and full_batches([], 4) == []
    for n, b in ((87, 64), (1, 3), (100, 7)):
        out = full_batches(range(n), b)
        assert len(out) % b == 0 and len(out) // b == -(-n // b) and set(out) == set(range(n))


def test_the_fast_path_trains_through_an_epochs_short_batch(tmp_path: Path) -> None:
    """87 samples in batches of 64, the main job's frames, 40 steps in a child process: with the
    epoch's short batch let through (23), torch 2.13's channels-last oneDNN convolution backward
    corrupts the heap within a few steps (measured: SIGSEGV in 2 s); full batches train through."""
    script = Path(__file__).parent / "support" / "fast_short_batch.py"
    repo = Path(__file__).resolve().parents[2]
    path = os.pathsep.join([str(repo / "sdk"), str(repo / "policy"), os.environ.get("PYTHONPATH", "")])
    env = {**os.environ, "PYTHONPATH": path, "MALLOC_CHECK_": "3"}  # glibc checks the heap on every free
    r = subprocess.run(
        [sys.executable, str(script), "87", "40", str(tmp_path / "run")],
        env=env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert r.returncode == 0 and "trained 40 steps" in r.stdout, (r.returncode, r.stderr[-2000:])
