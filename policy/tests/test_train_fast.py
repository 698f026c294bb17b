"""The training fast path (TrainConfig.fast: fused AdamW, foreach EMA, bf16 autocast where native)
trains what the plain path trains, and resumes exactly."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch
from torch.utils.data import Dataset

from tilde_policy.checkpoint import checkpoint_dir_for, resolve_checkpoint
from tilde_policy.config.configuration_models import DiffusionConfig
from tilde_policy.config.configuration_train import TrainConfig
from tilde_policy.models import DiffusionPolicy
from tilde_policy.train import bf16_native, fast_autocast, make_optimizer, train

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
    out: Path, fast: bool, steps: int = 40, resume: Path | None = None, **kw: Any
) -> tuple[DiffusionPolicy, list[float]]:
    torch.manual_seed(0)
    policy = DiffusionPolicy(CFG)
    settings: dict[str, Any] = {"checkpoint_every": 1000, **kw}
    cfg = TrainConfig(steps=steps, batch_size=8, lr=1e-3, warmup_steps=2, log_every=1, out_dir=str(out), fast=fast,
                      **settings)  # fmt: skip
    result = train(policy, Images(), cfg, policy_type="dp", resume_from=resume, progress=False)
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
    straight, _ = _run(tmp_path / "straight", True, steps=10)
    _run(tmp_path / "first", True, steps=10, checkpoint_every=4)
    resumed, _ = _run(tmp_path / "resumed", True, steps=10, resume=checkpoint_dir_for(tmp_path / "first", 4))
    for (k, a), b in zip(straight.state_dict().items(), resumed.state_dict().values(), strict=True):
        assert torch.equal(a, b), k
