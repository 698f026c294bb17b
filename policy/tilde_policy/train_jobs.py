"""The training jobs behind `tilde-policy train`, `finetune` and `distill`, as library calls: a policy
trained on a replay buffer, fresh or resumed exactly from a checkpoint, a checkpoint fine-tuned on
several buffers (demos plus corrections) in its own action space, and a few-step consistency policy
distilled from a diffusion policy checkpoint. `overrides` are TrainConfig fields
given by the caller (the command line's flags); the rest comes from TrainConfig or the checkpoint."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, cast

from torch.utils.data import ConcatDataset, Dataset

from tilde_policy.checkpoint import (
    CheckpointError,
    load_checkpoint,
    load_normalizer_state,
    load_policy_configs,
    load_weights,
    resolve_checkpoint,
)
from tilde_policy.config.configuration_data import DataConfig
from tilde_policy.config.configuration_models import ConsistencyConfig, DiffusionConfig, ModelConfig
from tilde_policy.config.configuration_train import TrainConfig
from tilde_policy.data import Normalizer, SequenceDataset, make_datasets, split_episodes
from tilde_policy.data.in_memory import InMemoryWindows
from tilde_policy.models import ConsistencyPolicy, DiffusionPolicy, make_policy
from tilde_policy.train import TrainResult, dist_info_from_env, seed_everything, train
from tilde_sdk.dataset import ReplayBuffer

DEFAULT_STEPS = 100_000  # when neither the caller nor the checkpoint gives steps or epochs


def train_config(base: Mapping[str, Any] | None, overrides: Mapping[str, Any], out_dir: str | Path) -> TrainConfig:
    """`base` (a checkpoint's training config, or None for TrainConfig's defaults) with `overrides` on
    top; steps and epochs replace each other, so a given one drops the base's."""
    values: dict[str, Any] = dict(base or {})
    if "steps" in overrides or "epochs" in overrides:
        values.pop("steps", None)
        values.pop("epochs", None)
    values.update(overrides)
    values["out_dir"] = str(out_dir)
    if "steps" not in values and "epochs" not in values:
        values["steps"] = DEFAULT_STEPS
    return TrainConfig.from_dict(values)


def train_on_buffer(
    policy_type: str,
    policy_cfg: ModelConfig,
    data_cfg: DataConfig,
    cfg: TrainConfig,
    resume_from: Path | None = None,
    progress: bool = True,
) -> TrainResult:
    """A new `policy_type` policy trained on `data_cfg`'s buffer (its train/val split); from
    `resume_from`'s full state when given."""
    seed_everything(cfg.seed)
    train_ds, val_ds, normalizer = make_datasets(data_cfg)
    return train(
        make_policy(policy_cfg),
        train_ds,
        cfg,
        val_ds=val_ds,
        normalizer=normalizer,
        data_config=data_cfg,
        policy_type=policy_type,
        resume_from=resume_from,
        progress=progress,
    )


def resume_training(
    ckpt_or_run: str | Path, data: str | Path, out_dir: str | Path, overrides: Mapping[str, Any], progress: bool = True
) -> TrainResult:
    """Training resumed exactly from a checkpoint (or a run's latest): its policy, data and training
    configs, `overrides` on the training ones, `data` in place of the buffer it was trained on."""
    ckpt = resolve_checkpoint(ckpt_or_run)
    policy_type, policy_cfg, data_cfg, raw = load_policy_configs(ckpt)
    if Path(data_cfg.path).resolve() != Path(data).resolve():
        data_cfg = dataclasses.replace(data_cfg, path=data)
    if "batch_size" not in overrides:
        overrides = {**overrides, "batch_size": resume_batch_size(ckpt, dist_info_from_env().world_size)}
    cfg = train_config(raw["train"], overrides, out_dir)
    return train_on_buffer(policy_type, policy_cfg, data_cfg, cfg, resume_from=ckpt, progress=progress)


def resume_batch_size(ckpt: str | Path, world_size: int) -> int:
    """The per-process batch that keeps `ckpt`'s global batch (its batch_size x world_size) on
    `world_size` processes: a 2-rank run resumed by one process takes twice the batch, and back."""
    state = load_checkpoint(ckpt)
    global_batch = state.batch_size * state.world_size
    if global_batch % world_size:
        raise ValueError(
            f"{ckpt}: its global batch {state.batch_size} x {state.world_size} = {global_batch} does not split over "
            f"{world_size} processes; resume it on a number of processes that divides {global_batch}"
        )
    return global_batch // world_size


def _datasets_normalised_by(
    normalizer: Normalizer, data_cfg: DataConfig, data: Sequence[str | Path]
) -> tuple[Dataset[Any], Dataset[Any] | None]:
    """Training and validation windows of every buffer in `data`, each split with `data_cfg`'s
    settings and all normalised by `normalizer` (a checkpoint's: its action space)."""
    train_parts: list[Dataset[Any]] = []
    val_parts: list[Dataset[Any]] = []
    for path in data:
        dcfg = dataclasses.replace(data_cfg, path=path, val_episodes=None)
        rb = ReplayBuffer(path)
        train_eps, val_eps = split_episodes(rb.n_episodes, dcfg.val_fraction, dcfg.seed, None)
        train_parts.append(SequenceDataset(dcfg, train_eps, normalizer, train=True, buffer=rb))
        if val_eps:
            val_parts.append(SequenceDataset(dcfg, val_eps, normalizer, train=False, buffer=rb))
    return ConcatDataset(train_parts), (ConcatDataset(val_parts) if val_parts else None)


def _checkpoint_normalizer(ckpt: Path, why: str) -> Normalizer:
    state = load_normalizer_state(ckpt)
    if state is None:
        raise CheckpointError(f"{ckpt}: no normalizer.safetensors; cannot {why} in the same action space")
    return Normalizer.from_state_dict(state)


def finetune(
    ckpt_or_run: str | Path,
    data: Sequence[str | Path],
    out_dir: str | Path,
    overrides: Mapping[str, Any],
    raw_weights: bool = False,
    progress: bool = True,
) -> TrainResult:
    """A checkpoint's policy (its EMA weights unless `raw_weights`) trained on every buffer in `data`,
    each split with the checkpoint's data settings and all normalised with the checkpoint's normaliser,
    so the action space does not move; a fresh optimiser and schedule at step 0."""
    ckpt = resolve_checkpoint(ckpt_or_run)
    policy_type, policy_cfg, data_cfg, raw = load_policy_configs(ckpt)
    cfg = train_config(raw["train"], overrides, out_dir)
    seed_everything(cfg.seed)
    normalizer = _checkpoint_normalizer(ckpt, "fine-tune")
    train_ds, val_ds = _datasets_normalised_by(normalizer, data_cfg, data)
    policy = make_policy(policy_cfg)
    policy.load_state_dict(load_weights(ckpt, ema=not raw_weights))
    return train(
        policy,
        train_ds,
        cfg,
        val_ds=val_ds,
        normalizer=normalizer,
        data_config=dataclasses.replace(data_cfg, path=data[0]),
        policy_type=policy_type,
        progress=progress,
    )


IN_MEMORY_BYTES = 1 << 30  # training windows held in memory up to this size


def _in_memory_if_fixed(ds: Dataset[Any], data_cfg: DataConfig) -> Dataset[Any]:
    """`ds` computed once and kept when its items never change (no augmentation) and fit in
    IN_MEMORY_BYTES: then a step costs the model's compute only, not zarr reads per item."""
    if data_cfg.random_crop or data_cfg.rotation_deg > 0 or data_cfg.joint_noise_mm > 0:
        return ds
    n = len(cast(Sequence[Any], ds))
    item = ds[0]
    size = sum(t.numel() * t.element_size() for t in [item["action"], *item["obs"].values()])
    return InMemoryWindows(ds, n) if n * size <= IN_MEMORY_BYTES else ds


# What distillation changes in the teacher's training settings unless the caller says otherwise: the
# student starts from the teacher's weights, so a short warm-up and DP's image-task rate.
DISTILL_DEFAULTS: dict[str, Any] = {"lr": 1e-4, "warmup_steps": 100, "steps": 2000}


def distill(
    teacher: str | Path,
    out_dir: str | Path,
    overrides: Mapping[str, Any],
    data: Sequence[str | Path] | None = None,
    student: Mapping[str, Any] | None = None,
    progress: bool = True,
) -> TrainResult:
    """A few-step consistency policy ("cp") distilled from a diffusion policy checkpoint (its EMA
    weights) on `data` (default: the buffer the teacher was trained on), in the teacher's action space.

    The student is the teacher's network and settings; `student` sets ConsistencyConfig's own fields
    (`num_inference_steps`, default 1; `grid_steps`, default the teacher's DDIM steps). Training
    settings: the teacher's, then DISTILL_DEFAULTS, then `overrides`."""
    ckpt = resolve_checkpoint(teacher)
    policy_type, teacher_cfg, data_cfg, raw = load_policy_configs(ckpt)
    if policy_type != "dp" or not isinstance(teacher_cfg, DiffusionConfig):
        raise CheckpointError(
            f"{ckpt}: distillation needs a diffusion policy ('dp') checkpoint, this is {policy_type!r}"
        )
    try:
        student_cfg = ConsistencyConfig.from_teacher(teacher_cfg, **dict(student or {}))
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"student settings: {exc}") from None
    # the teacher's length (steps or epochs) gives way to DISTILL_DEFAULTS', then to the caller's
    base = {k: v for k, v in raw["train"].items() if k not in ("steps", "epochs")}
    cfg = train_config({**base, **DISTILL_DEFAULTS}, overrides, out_dir)
    seed_everything(cfg.seed)
    normalizer = _checkpoint_normalizer(ckpt, "distil")
    paths = list(data) if data else [data_cfg.path]
    train_ds, val_ds = _datasets_normalised_by(normalizer, data_cfg, paths)
    train_ds = _in_memory_if_fixed(train_ds, data_cfg)
    teacher_policy = make_policy(teacher_cfg)
    teacher_policy.load_state_dict(load_weights(ckpt, ema=True))
    policy = ConsistencyPolicy(student_cfg)
    policy.load_state_dict(teacher_policy.state_dict())
    policy.set_teacher(cast(DiffusionPolicy, teacher_policy))
    return train(
        policy,
        train_ds,
        cfg,
        val_ds=val_ds,
        normalizer=normalizer,
        data_config=dataclasses.replace(data_cfg, path=paths[0]),
        policy_type="cp",
        progress=progress,
    )
