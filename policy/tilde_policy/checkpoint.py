"""Checkpoints as safetensors + JSON: nothing here ever unpickles a file.

A checkpoint is a directory::

    config.json              {"format_version", "policy_type", "policy": {...}, "data": {...} | null, "train": {...}}
    model.safetensors        policy weights (state_dict of the unwrapped module)
    ema_model.safetensors    EMA weights (only when EMA is on)
    optimizer.safetensors    optimiser per-parameter tensors, keys "state.<param index>.<name>"
    optimizer.json           optimiser param_groups and any non-tensor per-parameter state
    scheduler.json           LR scheduler state_dict
    normalizer.safetensors   the data normaliser's state_dict (when there is one)
    rng.safetensors          torch CPU/CUDA generator states and numpy's MT19937 key
    trainer_state.json       step, epoch, seed, world size, batch size, python/numpy RNG scalars

Loading uses only `safetensors.torch.load_file` and `json.load`; a file that is not valid
safetensors (say a pickle renamed ``model.safetensors``) raises instead of being executed.
"""

from __future__ import annotations

import dataclasses
import json
import os
import random
import shutil
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Protocol, TypeVar

import numpy as np
import torch
from safetensors.torch import load_file, save_file

from tilde_policy.config.configuration_data import DataConfig
from tilde_policy.config.configuration_models import POLICY_CONFIGS, ModelConfig

T = TypeVar("T")

FORMAT_VERSION = 1
CONFIG_FILE = "config.json"
MODEL_FILE = "model.safetensors"
EMA_FILE = "ema_model.safetensors"
OPTIMIZER_FILE = "optimizer.safetensors"
OPTIMIZER_META_FILE = "optimizer.json"
SCHEDULER_FILE = "scheduler.json"
NORMALIZER_FILE = "normalizer.safetensors"
RNG_FILE = "rng.safetensors"
TRAINER_STATE_FILE = "trainer_state.json"
CHECKPOINTS_DIR = "checkpoints"


class StateDictLike(Protocol):
    def state_dict(self) -> Mapping[str, Any]: ...

    def load_state_dict(self, state_dict: Mapping[str, Any], /) -> Any: ...


class CheckpointError(RuntimeError):
    """A checkpoint directory is missing a component or holds an unreadable one."""


# --------------------------------------------------------------------------------------------- tensors


def _save_tensors(tensors: Mapping[str, torch.Tensor], path: Path) -> None:
    # clone() breaks storage sharing (tied weights), which safetensors refuses to save.
    save_file({k: v.detach().cpu().contiguous().clone() for k, v in tensors.items()}, str(path))


def _load_tensors(path: Path) -> dict[str, torch.Tensor]:
    if not path.is_file():
        raise CheckpointError(f"missing checkpoint component {path}")
    try:
        tensors: dict[str, torch.Tensor] = load_file(str(path), device="cpu")
    except Exception as exc:  # safetensors raises its own error types for malformed headers
        raise CheckpointError(f"{path} is not a valid safetensors file: {exc}") from exc
    return tensors


def _write_json(obj: Any, path: Path) -> None:
    path.write_text(json.dumps(obj, indent=2, sort_keys=True) + "\n")


def _read_json(path: Path) -> Any:
    if not path.is_file():
        raise CheckpointError(f"missing checkpoint component {path}")
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CheckpointError(f"{path} is not valid JSON: {exc}") from exc


# ------------------------------------------------------------------------------------------ optimiser


def _optimizer_to_files(state: Mapping[str, Any]) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    tensors: dict[str, torch.Tensor] = {}
    scalars: dict[str, dict[str, Any]] = {}
    for pid, pstate in state["state"].items():
        for name, value in pstate.items():
            if isinstance(value, torch.Tensor):
                tensors[f"state.{pid}.{name}"] = value
            else:
                scalars.setdefault(str(pid), {})[name] = value
    meta = {"param_groups": state["param_groups"], "scalar_state": scalars}
    return tensors, meta


def _optimizer_from_files(tensors: Mapping[str, torch.Tensor], meta: Mapping[str, Any]) -> dict[str, Any]:
    state: dict[int, dict[str, Any]] = {}
    for key, value in tensors.items():
        _, pid, name = key.split(".", 2)
        state.setdefault(int(pid), {})[name] = value
    for pid, extra in meta["scalar_state"].items():
        state.setdefault(int(pid), {}).update(extra)
    groups = []
    for group in meta["param_groups"]:
        group = dict(group)
        if isinstance(group.get("betas"), list):
            group["betas"] = tuple(group["betas"])
        groups.append(group)
    return {"state": state, "param_groups": groups}


# ------------------------------------------------------------------------------------------------ RNG


def _rng_state() -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    tensors = {"torch_cpu": torch.get_rng_state()}
    if torch.cuda.is_available() and torch.cuda.is_initialized():  # type: ignore[no-untyped-call]
        for i, s in enumerate(torch.cuda.get_rng_state_all()):
            tensors[f"torch_cuda_{i}"] = s
    np_state = typing.cast(tuple[Any, ...], np.random.get_state(legacy=True))
    tensors["numpy_keys"] = torch.from_numpy(np.asarray(np_state[1], dtype=np.int64))
    py_version, py_internal, py_gauss = random.getstate()
    scalars = {
        "numpy": {"pos": int(np_state[2]), "has_gauss": int(np_state[3]), "cached_gaussian": float(np_state[4])},
        "python": {"version": py_version, "internal": list(py_internal), "gauss_next": py_gauss},
    }
    return tensors, scalars


def _set_rng_state(tensors: Mapping[str, torch.Tensor], scalars: Mapping[str, Any]) -> None:
    torch.set_rng_state(tensors["torch_cpu"])
    cuda = [tensors[k] for k in sorted((k for k in tensors if k.startswith("torch_cuda_")), key=lambda k: int(k[11:]))]
    if cuda and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(cuda[: torch.cuda.device_count()])
    np_s = scalars["numpy"]
    keys = tensors["numpy_keys"].numpy().astype(np.uint32)
    np.random.set_state(("MT19937", keys, np_s["pos"], np_s["has_gauss"], np_s["cached_gaussian"]))
    py = scalars["python"]
    random.setstate((py["version"], tuple(py["internal"]), py["gauss_next"]))


# --------------------------------------------------------------------------------------------- config


def config_to_dict(cfg: Any) -> Any:
    """A dataclass (possibly nested) as JSON-ready data; tuples become lists."""
    if dataclasses.is_dataclass(cfg) and not isinstance(cfg, type):
        return {f.name: config_to_dict(getattr(cfg, f.name)) for f in dataclasses.fields(cfg)}
    if isinstance(cfg, tuple | list):
        return [config_to_dict(v) for v in cfg]
    if isinstance(cfg, dict):
        return {str(k): config_to_dict(v) for k, v in cfg.items()}
    if isinstance(cfg, Path):
        return str(cfg)
    return cfg


def _coerce(tp: Any, value: Any) -> Any:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp) and isinstance(tp, type) and isinstance(value, dict):
        return config_from_dict(tp, value)
    if origin is tuple and isinstance(value, list):
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(args[0], v) for v in value)
        if args and len(args) == len(value):
            return tuple(_coerce(a, v) for a, v in zip(args, value, strict=True))
        return tuple(value)
    if origin in (typing.Union, types.UnionType):
        for arg in typing.get_args(tp):
            if arg is type(None):
                continue
            if typing.get_origin(arg) is tuple and isinstance(value, list):
                return _coerce(arg, value)
            if dataclasses.is_dataclass(arg) and isinstance(value, dict):
                return _coerce(arg, value)
            if arg is Path and isinstance(value, str):
                return Path(value)
        return value
    if tp is Path and isinstance(value, str):
        return Path(value)
    return value


def config_from_dict(cls: type[T], data: Mapping[str, Any]) -> T:
    """Rebuild dataclass `cls` from `config_to_dict` output (lists back to tuples, nested dataclasses)."""
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - names)
    if unknown:
        raise CheckpointError(f"unknown {cls.__name__} keys in checkpoint config: {unknown}")
    kwargs = {k: _coerce(hints.get(k, Any), v) for k, v in data.items()}
    return cls(**kwargs)


# ---------------------------------------------------------------------------------------- save / load


@dataclasses.dataclass
class TrainerState:
    step: int
    epoch: int = 0
    seed: int = 0
    world_size: int = 1
    batch_size: int = 0


def save_checkpoint(
    ckpt_dir: str | Path,
    *,
    model: torch.nn.Module,
    config: Mapping[str, Any],
    trainer_state: TrainerState,
    ema_model: torch.nn.Module | None = None,
    optimizer: torch.optim.Optimizer | None = None,
    scheduler: torch.optim.lr_scheduler.LRScheduler | None = None,
    normalizer: StateDictLike | None = None,
) -> Path:
    """Write a checkpoint directory atomically (into ``<dir>.tmp`` then renamed); returns the path.

    `config` is the JSON-ready run description: ``{"policy_type", "policy", "data", "train"}``.
    """
    ckpt_dir = Path(ckpt_dir)
    if "policy_type" not in config:
        raise ValueError("config must carry a 'policy_type' tag")
    tmp = ckpt_dir.with_name(ckpt_dir.name + ".tmp")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    _write_json({"format_version": FORMAT_VERSION, **config}, tmp / CONFIG_FILE)
    _save_tensors(model.state_dict(), tmp / MODEL_FILE)
    if ema_model is not None:
        _save_tensors(ema_model.state_dict(), tmp / EMA_FILE)
    if optimizer is not None:
        tensors, meta = _optimizer_to_files(optimizer.state_dict())
        _save_tensors(tensors, tmp / OPTIMIZER_FILE)
        _write_json(meta, tmp / OPTIMIZER_META_FILE)
    if scheduler is not None:
        _write_json(scheduler.state_dict(), tmp / SCHEDULER_FILE)
    if normalizer is not None:
        _save_tensors(dict(normalizer.state_dict()), tmp / NORMALIZER_FILE)
    rng_tensors, rng_scalars = _rng_state()
    _save_tensors(rng_tensors, tmp / RNG_FILE)
    _write_json({**dataclasses.asdict(trainer_state), "rng": rng_scalars}, tmp / TRAINER_STATE_FILE)
    if ckpt_dir.exists():
        shutil.rmtree(ckpt_dir)
    os.replace(tmp, ckpt_dir)
    return ckpt_dir


def load_config(ckpt_dir: str | Path) -> dict[str, Any]:
    """The checkpoint's ``config.json`` (raw JSON dict)."""
    data = _read_json(Path(ckpt_dir) / CONFIG_FILE)
    if not isinstance(data, dict) or "policy_type" not in data:
        raise CheckpointError(f"{ckpt_dir}/{CONFIG_FILE} has no 'policy_type' tag")
    if data.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(f"unsupported checkpoint format_version {data.get('format_version')!r}")
    return data


def load_policy_configs(ckpt_dir: str | Path) -> tuple[str, ModelConfig, DataConfig, dict[str, Any]]:
    """(policy type, policy config, data config, the whole ``config.json``) a checkpoint was trained with."""
    raw = load_config(ckpt_dir)
    policy_type = raw["policy_type"]
    if policy_type not in POLICY_CONFIGS:
        raise CheckpointError(f"{ckpt_dir}: unknown policy_type {policy_type!r}")
    policy_cfg = config_from_dict(POLICY_CONFIGS[policy_type], raw["policy"])
    return policy_type, policy_cfg, DataConfig.from_dict(raw["data"]), raw


def load_normalizer_state(ckpt_dir: str | Path) -> dict[str, torch.Tensor] | None:
    path = Path(ckpt_dir) / NORMALIZER_FILE
    return _load_tensors(path) if path.exists() else None


def load_weights(ckpt_dir: str | Path, ema: bool = True) -> dict[str, torch.Tensor]:
    """The policy weights: the EMA copy when there is one and `ema`, else the raw ones."""
    ckpt_dir = Path(ckpt_dir)
    path = ckpt_dir / EMA_FILE
    return _load_tensors(path if ema and path.exists() else ckpt_dir / MODEL_FILE)


def load_checkpoint(
    ckpt_dir: str | Path,
    *,
    model: torch.nn.Module | None = None,
    ema_model: torch.nn.Module | None = None,
    optimizer: torch.optim.Optimizer | None = None,
    scheduler: torch.optim.lr_scheduler.LRScheduler | None = None,
    normalizer: StateDictLike | None = None,
    restore_rng: bool = False,
) -> TrainerState:
    """Load the requested components in place (strict key matching) and return the trainer state.

    With ``restore_rng`` the torch/numpy/python global generators are set to their saved states,
    which is what makes a resumed run bitwise identical to an uninterrupted one.
    """
    ckpt_dir = Path(ckpt_dir)
    if not ckpt_dir.is_dir():
        raise CheckpointError(f"{ckpt_dir} is not a checkpoint directory")
    load_config(ckpt_dir)  # validates the format tag
    if model is not None:
        model.load_state_dict(_load_tensors(ckpt_dir / MODEL_FILE))
    if ema_model is not None:
        ema_model.load_state_dict(_load_tensors(ckpt_dir / EMA_FILE))
    if optimizer is not None:
        tensors = _load_tensors(ckpt_dir / OPTIMIZER_FILE)
        meta = _read_json(ckpt_dir / OPTIMIZER_META_FILE)
        optimizer.load_state_dict(_optimizer_from_files(tensors, meta))
    if scheduler is not None:
        scheduler.load_state_dict(_read_json(ckpt_dir / SCHEDULER_FILE))
    if normalizer is not None:
        normalizer.load_state_dict(_load_tensors(ckpt_dir / NORMALIZER_FILE))
    raw = _read_json(ckpt_dir / TRAINER_STATE_FILE)
    if restore_rng:
        _set_rng_state(_load_tensors(ckpt_dir / RNG_FILE), raw["rng"])
    return TrainerState(
        step=int(raw["step"]),
        epoch=int(raw["epoch"]),
        seed=int(raw["seed"]),
        world_size=int(raw["world_size"]),
        batch_size=int(raw["batch_size"]),
    )


def checkpoint_dir_for(out_dir: str | Path, step: int) -> Path:
    return Path(out_dir) / CHECKPOINTS_DIR / f"{step:08d}"


def resolve_checkpoint(path: str | Path) -> Path:
    """`path` itself if it is a checkpoint, else the latest checkpoint under a run's out_dir."""
    path = Path(path)
    if (path / CONFIG_FILE).is_file() and (path / TRAINER_STATE_FILE).is_file():
        return path
    root = path / CHECKPOINTS_DIR
    steps = sorted(p for p in root.iterdir() if p.is_dir() and p.name.isdigit()) if root.is_dir() else []
    if not steps:
        raise CheckpointError(f"no checkpoint found at {path}")
    return steps[-1]
