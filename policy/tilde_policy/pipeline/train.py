"""Stage 3, training: the compact policy's configs (the main job's DP, or the BC and IBC baselines of
the evaluation suite's ablation) and its training on a replay buffer, the windows held in memory."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

from tilde_policy.config.configuration_data import DataConfig
from tilde_policy.config.configuration_models import BCConfig, DiffusionConfig, IBCConfig, ModelConfig
from tilde_policy.config.configuration_pipeline import CAMERA, DemoConfig
from tilde_policy.config.configuration_train import TrainConfig
from tilde_policy.data import make_datasets
from tilde_policy.data.in_memory import InMemoryWindows
from tilde_policy.models import make_policy
from tilde_policy.reader import start_from_reader, train_reader
from tilde_policy.train import seed_everything, train
from tilde_sdk.world.tasks.registry import task_spec


def policy_configs(
    buffer: Path, cfg: DemoConfig, policy_type: str = "dp", cameras: tuple[str, ...] = (CAMERA,)
) -> tuple[ModelConfig, DataConfig]:
    """The compact policy: DP (the main job), or the BC and IBC baselines for the ablation, with the
    in-hand camera or (cameras=()) state only. The same encoder, horizons and data for all three. No
    crop or rotation augmentation: they move the block in the image, i.e. change the answer."""
    common: dict[str, Any] = {
        "cameras": cameras,
        "image_size": cfg.image_size,
        "horizon": cfg.horizon,
        "n_obs_steps": cfg.n_obs_steps,
        "n_action_steps": cfg.n_action_steps,
        "encoder_width": cfg.encoder_width,
        "num_keypoints": cfg.num_keypoints,
        "encoder_stem": cfg.encoder_stem,
    }
    policy: ModelConfig
    if policy_type == "dp":
        policy = DiffusionConfig(
            **common,
            down_dims=cfg.down_dims,
            num_inference_steps=cfg.num_inference_steps,
            prediction_type="sample",
        )
    elif policy_type == "bc":
        policy = BCConfig(**common, hidden_dims=cfg.mlp_dims)
    elif policy_type == "ibc":
        policy = IBCConfig(**common, hidden_dims=cfg.mlp_dims)
    else:
        raise ValueError(f"policy_type must be dp, bc or ibc, got {policy_type!r}")
    data = DataConfig(
        path=buffer,
        cameras=cameras,
        n_obs_steps=cfg.n_obs_steps,
        horizon=cfg.horizon,
        n_action_steps=cfg.window_action_steps,
        downsample=cfg.downsample,
        val_fraction=0.0,
        image_size=cfg.image_size,
        random_crop=False,
        rotation_deg=0.0,
        joint_noise_mm=0.0,
    )
    return policy, data


def _quiet(_line: str) -> None:
    pass


def train_policy(
    buffer: Path,
    out_dir: Path,
    cfg: DemoConfig,
    progress: bool = True,
    policy_type: str = "dp",
    cameras: tuple[str, ...] = (CAMERA,),
) -> tuple[Path, list[tuple[int, float]]]:
    """Train the compact policy on `buffer`; returns (last checkpoint, the (step, loss) log)."""
    policy_cfg, data_cfg = policy_configs(buffer, cfg, policy_type, cameras)
    seed_everything(cfg.seed)
    train_ds, _, normalizer = make_datasets(data_cfg)
    windows = InMemoryWindows(train_ds, len(train_ds))
    policy = make_policy(policy_cfg)
    if cameras and cfg.encoder_init is not None:
        start_from_reader(policy, Path(cfg.encoder_init), policy_cfg, cfg.freeze_encoder)
    elif cameras and cfg.reader is not None:  # a reader of this task, its scenes posed from `buffer`
        path = out_dir / "reader.pt"
        rcfg = replace(cfg.reader, seed=cfg.seed)
        train_reader(task_spec(cfg.task), buffer, path, rcfg, policy_cfg, cfg.frames, print if progress else _quiet)
        start_from_reader(policy, path, policy_cfg, cfg.freeze_encoder)
    tcfg = TrainConfig(
        steps=cfg.train_steps,
        batch_size=min(cfg.batch_size, len(windows)),
        lr=cfg.lr,
        warmup_steps=min(50, cfg.train_steps // 10),
        seed=cfg.seed,
        val_every=cfg.train_steps,
        checkpoint_every=cfg.train_steps,
        out_dir=str(out_dir),
        log_every=max(1, cfg.train_steps // 20),
        cpu_threads="auto",  # the cores other work leaves free (a busy machine trained 6x slower)
        fast=cfg.fast,
    )
    result = train(
        policy, windows, tcfg, normalizer=normalizer, data_config=data_cfg, policy_type=policy_type, progress=progress
    )
    if result.last_checkpoint is None:
        raise RuntimeError("training wrote no checkpoint")
    return Path(result.last_checkpoint), [(int(a), float(b)) for a, b in result.train_losses]
