"""Training-loop configuration (optimiser, schedule, EMA, checkpointing, devices).

Defaults follow Diffusion Policy (Chi et al. 2023) for real-robot image tasks: AdamW with
lr 1e-4, betas (0.95, 0.999), weight decay 1e-6, a cosine schedule with 500 warm-up steps,
batch 64 and an EMA of the weights (decay 1 - (1+step)^-0.75, capped at 0.9999).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from tilde_policy.threads import check_cpu_threads

DEVICES = ("cpu", "cuda")


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_real(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


@dataclass(frozen=True)
class TrainConfig:
    """How to train: set exactly one of `steps` (optimiser steps) or `epochs`."""

    steps: int | None = None
    epochs: int | None = None
    batch_size: int = 64
    lr: float = 1e-4
    betas: tuple[float, float] = (0.95, 0.999)
    weight_decay: float = 1e-6
    warmup_steps: int = 500
    seed: int = 42
    val_every: int = 1000
    checkpoint_every: int = 5000
    out_dir: str = "outputs/train"
    device: str = "cpu"
    ema: bool = True
    ema_power: float = 0.75
    ema_max_decay: float = 0.9999
    num_workers: int = 0
    log_every: int = 50
    # CPU threads: None keeps torch's setting; a number fixes it; "auto" follows the cores other work
    # leaves free, re-checked every 10 s (tilde_policy.threads: on a shared machine a thread per core
    # trains several times slower than one per free core).
    cpu_threads: int | str | None = None
    # The fast path (train.py): AdamW's fused kernel, the EMA in foreach ops, the encoder's weights
    # channels-last, and the forward under bf16 autocast where the device computes bf16 natively
    # (CUDA; CPUs with AVX-512 BF16 or AMX). Every batch full (an epoch's last one filled up with its
    # first samples): torch 2.13's channels-last oneDNN convolution backward corrupts the heap once
    # the batch size changes (docs/policy.md). Same results within noise (bench/policy.py).
    fast: bool = False

    def __post_init__(self) -> None:
        if (self.steps is None) == (self.epochs is None):
            raise ValueError(f"set exactly one of steps or epochs (got steps={self.steps!r}, epochs={self.epochs!r})")
        for name in ("steps", "epochs"):
            value = getattr(self, name)
            if value is not None and (not _is_int(value) or value < 1):
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        for name in ("batch_size", "val_every", "checkpoint_every", "log_every"):
            value = getattr(self, name)
            if not _is_int(value) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        check_cpu_threads(self.cpu_threads)
        for name in ("warmup_steps", "num_workers"):
            value = getattr(self, name)
            if not _is_int(value) or value < 0:
                raise ValueError(f"{name} must be a non-negative integer, got {value!r}")
        if not _is_int(self.seed) or not 0 <= self.seed < 2**63:
            raise ValueError(f"seed must be an integer in [0, 2**63), got {self.seed!r}")
        if not _is_real(self.lr) or not math.isfinite(self.lr) or self.lr <= 0:
            raise ValueError(f"lr must be a finite number > 0, got {self.lr!r}")
        if not _is_real(self.weight_decay) or not math.isfinite(self.weight_decay) or self.weight_decay < 0:
            raise ValueError(f"weight_decay must be a finite number >= 0, got {self.weight_decay!r}")
        betas: Any = self.betas
        if not isinstance(betas, tuple | list) or len(betas) != 2 or not all(_is_real(b) for b in betas):
            raise ValueError(f"betas must be a pair of numbers, got {betas!r}")
        if not all(0.0 <= float(b) < 1.0 for b in betas):
            raise ValueError(f"betas must each lie in [0, 1), got {tuple(betas)!r}")
        object.__setattr__(self, "betas", (float(betas[0]), float(betas[1])))
        if not isinstance(self.out_dir, str) or not self.out_dir.strip():
            raise ValueError(f"out_dir must be a non-empty path string, got {self.out_dir!r}")
        if self.device not in DEVICES:
            raise ValueError(f"device must be one of {DEVICES}, got {self.device!r}")
        if not isinstance(self.ema, bool):
            raise ValueError(f"ema must be True or False, got {self.ema!r}")
        if not isinstance(self.fast, bool):
            raise ValueError(f"fast must be True or False, got {self.fast!r}")
        if not _is_real(self.ema_power) or not self.ema_power > 0:
            raise ValueError(f"ema_power must be > 0, got {self.ema_power!r}")
        if not _is_real(self.ema_max_decay) or not 0.0 <= self.ema_max_decay < 1.0:
            raise ValueError(f"ema_max_decay must lie in [0, 1), got {self.ema_max_decay!r}")

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (tuples become lists)."""
        out = dataclasses.asdict(self)
        out["betas"] = list(self.betas)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        """Inverse of `to_dict`; unknown keys are an error rather than silently dropped."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown TrainConfig keys: {unknown}")
        return cls(**data)
