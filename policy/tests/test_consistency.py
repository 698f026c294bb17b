"""The few-step consistency policy: its config, its grid, that distillation learns the teacher's DDIM
map (and does not with the distillation loss zeroed), checkpoints and the `tilde-policy distill` command."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest
import torch
from fixtures import make_replay_buffer
from torch.utils.data import Dataset

from tilde_policy.checkpoint import load_policy_configs, resolve_checkpoint
from tilde_policy.cli import main as cli_main
from tilde_policy.config.configuration_models import ConsistencyConfig, DiffusionConfig
from tilde_policy.config.configuration_train import TrainConfig
from tilde_policy.models import ConsistencyPolicy, DiffusionPolicy, make_policy
from tilde_policy.runner import load_policy
from tilde_policy.train import train

H, A = 8, 2
TOY: dict[str, Any] = dict(
    cameras=(), state_dim=2, action_dim=A, n_obs_steps=1, horizon=H, n_action_steps=4,
    down_dims=(16, 32), step_embed_dim=16, n_groups=4,
)  # fmt: skip


def _modes(state: torch.Tensor) -> list[torch.Tensor]:
    """The two action chunks (B, H, 2) a toy observation allows (an S-curve one way or the other)."""
    ph = torch.linspace(0, math.pi, H)
    out = []
    for m in (1.0, -1.0):
        a0 = 0.5 * state[:, 0, :1] + 0.4 * m * torch.sin(ph)[None]
        a1 = 0.3 * state[:, 0, 1:2] - 0.4 * m * torch.cos(ph)[None]
        out.append(torch.stack([a0, a1], -1))
    return out


class Bimodal(Dataset[dict[str, Any]]):
    def __init__(self, n: int, seed: int) -> None:
        g = torch.Generator().manual_seed(seed)
        self.state = torch.rand(n, 1, 2, generator=g) * 2 - 1
        pick = torch.rand(n, generator=g) < 0.5
        up, down = _modes(self.state)
        self.action = torch.where(pick.view(-1, 1, 1), up, down)

    def __len__(self) -> int:
        return len(self.state)

    def __getitem__(self, i: int) -> dict[str, Any]:
        return {"obs": {"state": self.state[i]}, "action": self.action[i]}


def _train(policy: torch.nn.Module, steps: int, lr: float, out: Path) -> None:
    cfg = TrainConfig(steps=steps, batch_size=64, lr=lr, warmup_steps=20, out_dir=str(out), checkpoint_every=10**6,
                      ema=False, seed=0)  # fmt: skip
    train(policy, Bimodal(512, 0), cfg, progress=False)


def _mode_error(policy: DiffusionPolicy, obs: dict[str, torch.Tensor], steps: int | None = None) -> float:
    with torch.no_grad():
        out = policy.predict_action(obs, generator=torch.Generator().manual_seed(7), num_inference_steps=steps)
    up, down = _modes(obs["state"])
    return float(torch.minimum(((out - up) ** 2).mean((1, 2)), ((out - down) ** 2).mean((1, 2))).mean())


def _gap(student: ConsistencyPolicy, teacher: DiffusionPolicy, obs: dict[str, torch.Tensor]) -> float:
    """Mean squared distance between the student's one pass and the teacher's DDIM-10 from the same noise."""
    student.eval()
    with torch.no_grad():
        ref = teacher.predict_action(obs, generator=torch.Generator().manual_seed(5))
        out = student.predict_action(obs, generator=torch.Generator().manual_seed(5))
    return float(((out - ref) ** 2).mean())


@pytest.fixture(scope="module")
def teacher(tmp_path_factory: pytest.TempPathFactory) -> DiffusionPolicy:
    torch.manual_seed(0)
    t = DiffusionPolicy(DiffusionConfig(**TOY))
    _train(t, 400, 3e-3, tmp_path_factory.mktemp("teacher"))
    return t.eval()


@pytest.mark.parametrize("zero_loss", [False, True], ids=["distilled", "loss-zeroed"])
def test_distillation_learns_the_teachers_ddim_map(
    teacher: DiffusionPolicy, tmp_path: Path, zero_loss: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """One pass of the student lands where the teacher's 10 DDIM steps land from the same noise; the
    same run with the loss multiplied by 0 stays where it started (the test's own mutation)."""
    obs = {"state": Bimodal(256, 1).state}
    student = ConsistencyPolicy(ConsistencyConfig(**TOY, grid_steps=10))
    student.load_state_dict(teacher.state_dict())
    student.set_teacher(teacher)
    before, err_before = _gap(student, teacher, obs), _mode_error(student, obs)
    if zero_loss:
        loss = ConsistencyPolicy.compute_loss
        monkeypatch.setattr(ConsistencyPolicy, "compute_loss", lambda self, b: loss(self, b) * 0.0)
    student.train()
    _train(student, 500, 1e-3, tmp_path)
    after, err_after = _gap(student, teacher, obs), _mode_error(student, obs)
    err_teacher, err_two = _mode_error(teacher, obs), _mode_error(student, obs, 2)
    learned = after < 0.3 * before and err_after < 0.6 * err_before
    assert learned != zero_loss, (
        f"gap to DDIM-10 {before:.3f} -> {after:.3f}; one-pass error to the nearest mode {err_before:.3f} -> "
        f"{err_after:.3f} (two passes {err_two:.3f}, teacher DDIM-10 {err_teacher:.3f})"
    )
    if not zero_loss:  # two passes are as good as the teacher's ten (measured 0.037 against 0.038)
        assert err_two < 1.5 * err_teacher, (err_two, err_teacher)
    # the teacher is not trained and not part of the student's weights
    assert not any(k.startswith("_teacher") for k in student.state_dict())
    assert all(not p.requires_grad for p in teacher.parameters())


def test_config_and_grid() -> None:
    cfg = ConsistencyConfig(**TOY)
    p = ConsistencyPolicy(cfg)
    assert (cfg.num_inference_steps, cfg.grid_steps, p.grid_step, p.top_timestep) == (1, 10, 10, 90)
    assert p.sampling_timesteps(1) == [90]
    assert p.sampling_timesteps(2) == [90, 40]
    assert p.sampling_timesteps(10) == list(range(90, -1, -10))
    with pytest.raises(ValueError, match="sampling steps"):
        p.sampling_timesteps(11)
    for bad, match in (
        ({"num_inference_steps": 11}, "must be <= grid_steps"),
        ({"grid_steps": 1}, "grid_steps must be in"),
        ({"use_ddpm": True}, "use_ddpm must be False"),
        ({"sigma_data": 0.0}, "sigma_data must be"),
    ):
        with pytest.raises(ValueError, match=match):
            ConsistencyConfig(**{**TOY, **bad})
    # the boundary: at the clean end f(x) = x, from the first grid step on f is the network's x0
    skip, out = p._scalings(torch.tensor([-1, 0, 90]), torch.float64)
    assert skip.flatten().tolist()[0] == 1.0 and out.flatten().tolist()[0] == 0.0
    assert skip.flatten()[1] < 3e-3 and skip.flatten()[2] < 1e-5
    assert isinstance(make_policy(cfg), ConsistencyPolicy)


def test_compute_loss_needs_a_matching_teacher() -> None:
    student = ConsistencyPolicy(ConsistencyConfig(**TOY))
    batch = Bimodal(4, 0)[0]
    batch = {"obs": {"state": batch["obs"]["state"][None]}, "action": batch["action"][None]}
    with pytest.raises(RuntimeError, match="needs a teacher"):
        student.compute_loss(batch)
    with pytest.raises(ValueError, match="differ in prediction_type"):
        student.set_teacher(DiffusionPolicy(DiffusionConfig(**TOY, prediction_type="sample")))
    with pytest.raises(ValueError, match="no DDPM sampler"):
        student.predict_action(batch["obs"], use_ddpm=True)


def _cli(*args: str | Path) -> int:
    return cli_main([str(a) for a in args])


def test_distill_command_round_trip(tmp_path: Path) -> None:
    """train a tiny DP, distil it by the command, load the student as the runner does: its settings
    are the teacher's with one sampling step, its weights as saved, a seeded sample reproduced."""
    buf = make_replay_buffer(tmp_path / "rb.zarr", n_episodes=3, lengths=24, image_size=(24, 32), cameras=("wrist",))
    small = ("--model-opt", "down_dims=[16,32]", "--model-opt", "encoder_width=8", "--model-opt", "num_keypoints=4",
             "--model-opt", "encoder_stem=\"small\"")  # fmt: skip
    common = ("--batch-size", "8", "--no-progress", "--checkpoint-every", "100", "--val-every", "100")
    shape = ("--image-size", "16", "24", "--horizon", "8", "--n-obs-steps", "2", "--n-action-steps", "4")
    assert _cli("train", "--data", buf, "--out", tmp_path / "dp", "--policy", "dp", *shape, "--steps", "3", *small,
                *common) == 0  # fmt: skip
    assert _cli("train", "--data", buf, "--out", tmp_path / "x", "--policy", "cp", "--steps", "1") != 0
    assert _cli("distill", "--teacher", tmp_path / "dp", "--out", tmp_path / "cp", "--steps", "4",
                "--sampling-steps", "2", *common) == 0  # fmt: skip
    assert _cli("distill", "--teacher", tmp_path / "cp", "--out", tmp_path / "cp2", "--steps", "1", *common) == 1

    ckpt = resolve_checkpoint(tmp_path / "cp")
    ptype, pcfg, dcfg, raw = load_policy_configs(ckpt)
    _, tcfg, tdata, _ = load_policy_configs(resolve_checkpoint(tmp_path / "dp"))
    assert ptype == "cp" and isinstance(pcfg, ConsistencyConfig) and isinstance(tcfg, DiffusionConfig)
    assert (pcfg.num_inference_steps, pcfg.grid_steps) == (2, tcfg.num_inference_steps)
    assert (pcfg.down_dims, pcfg.image_size, pcfg.horizon) == (tcfg.down_dims, tcfg.image_size, tcfg.horizon)
    assert dcfg == tdata and raw["train"]["steps"] == 4 and raw["train"]["lr"] == 1e-4
    lp = load_policy(ckpt)
    assert isinstance(lp.policy, ConsistencyPolicy) and lp.policy.teacher is None
    obs = {
        "state": torch.zeros(1, 2, 12),
        "img_wrist": torch.rand(1, 2, 3, 16, 24, generator=torch.Generator().manual_seed(0)),
    }
    a = lp.policy.predict_action(obs, generator=torch.Generator().manual_seed(1))
    b = load_policy(ckpt).policy.predict_action(obs, generator=torch.Generator().manual_seed(1))
    assert a.shape == (1, 8, 12) and torch.equal(a, b)
    with pytest.raises(RuntimeError, match="needs a teacher"):
        lp.policy.compute_loss({"obs": obs, "action": torch.zeros(1, 8, 12)})
