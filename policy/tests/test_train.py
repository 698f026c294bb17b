"""The training loop: config validation, LR schedule, learning, exact resume, DDP path, the CLI."""

from __future__ import annotations

import json
import math
import socket
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import torch
from torch import nn
from torch.utils.data import Dataset

from tilde_policy.checkpoint import checkpoint_dir_for, load_config, resolve_checkpoint
from tilde_policy.config.configuration_train import TrainConfig
from tilde_policy.train import TrainResult, cosine_with_warmup, make_scheduler, train

torch.set_num_threads(1)

N_OBS, HORIZON, DIM = 2, 4, 12


@dataclass(frozen=True)
class TinyConfig:
    hidden: int = 32
    n_obs_steps: int = N_OBS
    horizon: int = HORIZON


class TinyPolicy(nn.Module):
    """Stand-in with the policy interface; its loss draws noise from the global RNG, like diffusion."""

    def __init__(self, config: TinyConfig | None = None) -> None:
        super().__init__()
        self.config = config or TinyConfig()
        c = self.config
        self.net = nn.Sequential(
            nn.Linear(c.n_obs_steps * DIM + 3, c.hidden), nn.ReLU(), nn.Linear(c.hidden, HORIZON * DIM)
        )

    def _predict(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        state = obs["state"].flatten(1)
        img = obs["img_wrist"].mean(dim=(1, 3, 4))  # (B, 3)
        out: torch.Tensor = self.net(torch.cat([state, img], dim=1))
        return out.view(-1, HORIZON, DIM)

    def compute_loss(self, batch: dict[str, Any]) -> torch.Tensor:
        pred = self._predict(batch["obs"])
        target = batch["action"] + 0.01 * torch.randn_like(batch["action"])
        return nn.functional.mse_loss(pred, target)

    def predict_action(self, obs: dict[str, torch.Tensor], generator: torch.Generator | None = None) -> torch.Tensor:
        return self._predict(obs)


class TinyDataset(Dataset[dict[str, Any]]):
    """action = a fixed linear map of the state (learnable); items get train-time noise from the global RNG."""

    def __init__(self, n: int = 24, seed: int = 0, augment: bool = True) -> None:
        g = torch.Generator().manual_seed(seed)
        self.state = torch.rand(n, N_OBS, DIM, generator=g) * 2 - 1
        self.img = torch.rand(n, N_OBS, 3, 4, 4, generator=g)
        w = torch.randn(N_OBS * DIM, HORIZON * DIM, generator=torch.Generator().manual_seed(123)) * 0.2
        self.action = (self.state.flatten(1) @ w).view(n, HORIZON, DIM)
        self.augment = augment

    def __len__(self) -> int:
        return len(self.state)

    def __getitem__(self, i: int) -> dict[str, Any]:
        state = self.state[i]
        if self.augment:
            state = state + 0.001 * torch.randn_like(state)
        return {"obs": {"state": state, "img_wrist": self.img[i]}, "action": self.action[i]}


def tiny_cfg(out: Path, **kw: Any) -> TrainConfig:
    base: dict[str, Any] = dict(
        steps=10, batch_size=8, lr=1e-3, warmup_steps=2, val_every=5, checkpoint_every=1000, log_every=1
    )
    base.update(kw)
    return TrainConfig(out_dir=str(out), **base)


def run(out: Path, seed: int = 0, resume: Path | None = None, **kw: Any) -> tuple[TinyPolicy, TrainResult]:
    torch.manual_seed(seed)
    policy = TinyPolicy()
    result = train(
        policy,
        TinyDataset(),
        tiny_cfg(out, **kw),
        val_ds=TinyDataset(8, seed=1, augment=False),
        policy_type="custom",
        resume_from=resume,
        progress=False,
    )
    return policy, result


def state_tensors(ckpt: Path, name: str) -> dict[str, torch.Tensor]:
    from safetensors.torch import load_file

    return dict(load_file(str(ckpt / name)))


# ------------------------------------------------------------------------------------------- config


def test_train_config_defaults_follow_diffusion_policy() -> None:
    cfg = TrainConfig(steps=1)
    assert (cfg.lr, cfg.betas, cfg.weight_decay, cfg.warmup_steps, cfg.batch_size) == (
        1e-4,
        (0.95, 0.999),
        1e-6,
        500,
        64,
    )
    assert cfg.ema and cfg.ema_power == 0.75 and cfg.ema_max_decay == 0.9999
    assert TrainConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({}, "exactly one of steps or epochs"),
        ({"steps": 5, "epochs": 2}, "exactly one of steps or epochs"),
        ({"steps": 0}, "steps must be a positive integer"),
        ({"epochs": 1.5}, "epochs must be a positive integer"),
        ({"steps": 1, "batch_size": 0}, "batch_size must be a positive integer"),
        ({"steps": 1, "lr": 0.0}, "lr must be a finite number > 0"),
        ({"steps": 1, "lr": math.nan}, "lr must be a finite number > 0"),
        ({"steps": 1, "betas": (0.9,)}, "betas must be a pair"),
        ({"steps": 1, "betas": (0.9, 1.0)}, r"betas must each lie in \[0, 1\)"),
        ({"steps": 1, "weight_decay": -1.0}, "weight_decay must be a finite number >= 0"),
        ({"steps": 1, "warmup_steps": -1}, "warmup_steps must be a non-negative integer"),
        ({"steps": 1, "seed": -3}, "seed must be an integer"),
        ({"steps": 1, "val_every": 0}, "val_every must be a positive integer"),
        ({"steps": 1, "checkpoint_every": True}, "checkpoint_every must be a positive integer"),
        ({"steps": 1, "out_dir": " "}, "out_dir must be a non-empty path"),
        ({"steps": 1, "device": "tpu"}, "device must be one of"),
        ({"steps": 1, "ema": "yes"}, "ema must be True or False"),
        ({"steps": 1, "num_workers": -1}, "num_workers must be a non-negative integer"),
    ],
)
def test_train_config_rejects(kw: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        TrainConfig(**kw)


def test_train_config_unknown_key() -> None:
    with pytest.raises(ValueError, match="unknown TrainConfig keys"):
        TrainConfig.from_dict({"steps": 1, "learning_rate": 1e-3})


# ----------------------------------------------------------------------------------------- schedule


def test_cosine_with_warmup_values() -> None:
    assert cosine_with_warmup(0, 500, 10_000) == 0.0
    assert cosine_with_warmup(250, 500, 10_000) == pytest.approx(0.5)
    assert cosine_with_warmup(500, 500, 10_000) == pytest.approx(1.0)
    assert cosine_with_warmup(5250, 500, 10_000) == pytest.approx(0.5)
    assert cosine_with_warmup(10_000, 500, 10_000) == pytest.approx(0.0, abs=1e-12)
    assert cosine_with_warmup(12_000, 500, 10_000) == pytest.approx(0.0, abs=1e-12)
    assert cosine_with_warmup(0, 0, 10) == pytest.approx(1.0)


def test_scheduler_drives_optimizer_lr() -> None:
    p = nn.Parameter(torch.zeros(1))
    opt = torch.optim.AdamW([p], lr=1e-4)
    sched = make_scheduler(opt, warmup_steps=4, total_steps=12)
    lrs = []
    for _ in range(13):
        lrs.append(opt.param_groups[0]["lr"])
        opt.step()
        sched.step()
    assert lrs[0] == 0.0
    assert lrs[4] == pytest.approx(1e-4)
    assert lrs[8] == pytest.approx(0.5e-4)
    assert lrs[12] == pytest.approx(0.0, abs=1e-12)


# -------------------------------------------------------------------------------------------- loop


def test_loss_decreases_and_outputs_written(tmp_path: Path) -> None:
    _, result = run(tmp_path / "run", steps=60, lr=1e-2, warmup_steps=5, val_every=30)
    first = sum(loss for _, loss in result.train_losses[:5]) / 5
    last = sum(loss for _, loss in result.train_losses[-5:]) / 5
    assert last < 0.3 * first, (first, last)
    assert [s for s, _ in result.val_losses] == [30, 60]
    assert result.val_losses[1][1] < result.val_losses[0][1]
    assert result.last_checkpoint == checkpoint_dir_for(tmp_path / "run", 60)
    assert resolve_checkpoint(tmp_path / "run") == result.last_checkpoint
    assert load_config(result.last_checkpoint)["policy"] == {"hidden": 32, "n_obs_steps": 2, "horizon": 4}
    lines = (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()
    assert any("samples_per_s" in json.loads(line) for line in lines)


def test_resume_is_bitwise_identical_to_straight_run(tmp_path: Path) -> None:
    # 24 samples / batch 8 = 3 batches per epoch: step 4 is mid-epoch, so the sampler skip matters.
    straight, _ = run(tmp_path / "straight", steps=10)
    run(tmp_path / "first", steps=10, checkpoint_every=4)
    mid = checkpoint_dir_for(tmp_path / "first", 4)
    resumed, res = run(tmp_path / "resumed", seed=99, resume=mid, steps=10)
    assert res.step == 10 and res.train_losses[0][0] == 5
    for (k, a), b in zip(straight.state_dict().items(), resumed.state_dict().values(), strict=True):
        assert torch.equal(a, b), k
    final = checkpoint_dir_for(tmp_path / "straight", 10)
    for name in ("ema_model.safetensors", "optimizer.safetensors", "model.safetensors"):
        a_t, b_t = state_tensors(final, name), state_tensors(res.last_checkpoint or Path(), name)
        assert a_t.keys() == b_t.keys()
        assert all(torch.equal(a_t[k], b_t[k]) for k in a_t), name
    # the checkpoint at step 4 really is an earlier state, so the comparison above is not vacuous
    early = state_tensors(mid, "model.safetensors")
    assert not all(torch.equal(early[k], v) for k, v in straight.state_dict().items())


def test_augmentation_is_per_sample_so_workers_and_resume_do_not_change_it(tmp_path: Path) -> None:
    # each item's noise comes from (seed, epoch, index): a DataLoader worker draws what the main
    # process would, also after a mid-epoch resume
    straight, _ = run(tmp_path / "straight", steps=6)
    run(tmp_path / "first", steps=6, checkpoint_every=4)
    resumed, _ = run(tmp_path / "resumed", resume=checkpoint_dir_for(tmp_path / "first", 4), steps=6, num_workers=1)
    for (k, a), b in zip(straight.state_dict().items(), resumed.state_dict().values(), strict=True):
        assert torch.equal(a, b), k


def test_resume_refuses_a_different_batch_size(tmp_path: Path) -> None:
    _, first = run(tmp_path / "a", steps=4)
    with pytest.raises(ValueError, match="cannot resume exactly"):
        run(tmp_path / "b", resume=first.last_checkpoint, steps=8, batch_size=4)


def test_epochs_mode_counts_batches(tmp_path: Path) -> None:
    _, result = run(tmp_path / "e", steps=None, epochs=2, batch_size=10)  # ceil(24/10) = 3 per epoch
    assert result.step == 6


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_torchrun_env_single_rank_ddp_matches_plain(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    plain, _ = run(tmp_path / "plain", steps=4)
    for k, v in {"RANK": "0", "WORLD_SIZE": "1", "LOCAL_RANK": "0", "MASTER_ADDR": "127.0.0.1"}.items():
        monkeypatch.setenv(k, v)
    monkeypatch.setenv("MASTER_PORT", str(_free_port()))
    ddp, result = run(tmp_path / "ddp", steps=4)
    assert not torch.distributed.is_initialized()  # the loop tears down the group it created
    assert result.last_checkpoint is not None
    for a, b in zip(plain.state_dict().values(), ddp.state_dict().values(), strict=True):
        assert torch.equal(a, b)


# --------------------------------------------------------------------------------------- real policy


def test_cli_trains_resumes_and_finetunes_a_tiny_diffusion_policy(tmp_path: Path) -> None:
    from fixtures import make_replay_buffer

    from tilde_policy.cli import main
    from tilde_policy.config.configuration_models import DiffusionConfig
    from tilde_policy.models import make_policy

    tiny = [
        "--image-size", "16", "24", "--horizon", "8", "--n-action-steps", "4", "--downsample", "1",
        "--model-opt", "down_dims=[16,32]", "--model-opt", "encoder_width=8", "--model-opt", "step_embed_dim=16",
    ]  # fmt: skip
    common = ["--batch-size", "4", "--warmup-steps", "1", "--val-every", "2", "--no-progress"]
    replay_buffer = make_replay_buffer(tmp_path / "rb.zarr", 4, [20, 13, 30, 5], (24, 32), 0)
    out = tmp_path / "dp"
    assert main(["train", "--data", str(replay_buffer), "--out", str(out), "--policy", "dp", "--steps", "2",
                 "--checkpoint-every", "1", *tiny, *common]) == 0  # fmt: skip
    cfg = load_config(checkpoint_dir_for(out, 2))
    assert cfg["policy_type"] == "dp" and cfg["policy"]["down_dims"] == [16, 32] and cfg["data"]["horizon"] == 8
    # resume from step 1 up to step 2 in a new dir: same final weights as the straight run
    again = tmp_path / "dp-resumed"
    assert main(["train", "--data", str(replay_buffer), "--out", str(again), "--resume",
                 str(checkpoint_dir_for(out, 1)), *common]) == 0  # fmt: skip
    a = state_tensors(checkpoint_dir_for(out, 2), "model.safetensors")
    b = state_tensors(checkpoint_dir_for(again, 2), "model.safetensors")
    assert all(torch.equal(a[k], b[k]) for k in a)
    # finetune on demos + corrections: loads the weights, restarts the optimiser at step 0
    corrections = make_replay_buffer(tmp_path / "corr.zarr", 2, [12, 9], (24, 32), 1)
    ft = tmp_path / "ft"
    assert main(["finetune", "--from", str(out), "--data", str(replay_buffer), str(corrections), "--out", str(ft),
                 "--steps", "1", *common]) == 0  # fmt: skip
    ckpt = checkpoint_dir_for(ft, 1)
    policy = make_policy(config_from_json(ckpt))
    policy.load_state_dict(state_tensors(ckpt, "ema_model.safetensors"))
    obs = {"state": torch.zeros(1, 2, 12), "img_wrist": torch.rand(1, 2, 3, 16, 24)}
    action = policy.predict_action(obs, generator=torch.Generator().manual_seed(0))
    assert action.shape == (1, 8, 12)
    assert isinstance(policy.config, DiffusionConfig)


def config_from_json(ckpt: Path) -> Any:
    from tilde_policy.checkpoint import config_from_dict
    from tilde_policy.config.configuration_models import DiffusionConfig

    return config_from_dict(DiffusionConfig, load_config(ckpt)["policy"])
