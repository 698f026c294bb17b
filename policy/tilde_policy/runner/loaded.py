"""A trained policy with everything a runner needs to feed it: normaliser, data settings,
the buffer's rate and frame sizes."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

import torch

from tilde_policy.checkpoint import (
    CheckpointError,
    load_normalizer_state,
    load_policy_configs,
    load_weights,
    resolve_checkpoint,
)
from tilde_policy.config.configuration_data import DataConfig
from tilde_policy.data.normalizer import Normalizer
from tilde_policy.models import make_policy
from tilde_policy.models.base import Policy


@dataclass
class LoadedPolicy:
    policy: Policy  # in eval mode
    normalizer: Normalizer
    data: DataConfig
    rate_hz: float  # the replay buffer's rate
    frame_sizes: dict[str, tuple[int, int]] = field(default_factory=dict)  # camera -> stored (h, w)
    source: str = ""  # the checkpoint, for logs

    def __post_init__(self) -> None:
        if not self.rate_hz > 0:
            raise ValueError(f"rate_hz must be > 0, got {self.rate_hz}")
        cfg = self.policy.config
        missing = [c for c in cfg.cameras if c not in self.frame_sizes]
        if missing:
            raise ValueError(f"no stored frame size for cameras {missing} (have {sorted(self.frame_sizes)})")
        for c in cfg.cameras:
            h, w = self.frame_sizes[c]
            if h < cfg.image_size[0] or w < cfg.image_size[1]:
                raise ValueError(f"camera {c!r}: frames {h}x{w} are smaller than the policy's crop {cfg.image_size}")
        self.policy.eval()

    @property
    def step_s(self) -> float:
        """Seconds between the policy's steps: the buffer's period times the downsample factor."""
        return self.data.downsample / self.rate_hz

    @property
    def cameras(self) -> tuple[str, ...]:
        return self.policy.config.cameras

    @classmethod
    def from_parts(
        cls,
        policy: Policy,
        normalizer: Normalizer,
        data: DataConfig,
        *,
        rate_hz: float,
        frame_sizes: Mapping[str, tuple[int, int]] | None = None,
    ) -> LoadedPolicy:
        return cls(
            policy,
            normalizer,
            data,
            float(rate_hz),
            {k: (int(v[0]), int(v[1])) for k, v in (frame_sizes or {}).items()},
        )


def load_policy(path: str | Path, *, ema: bool = True, device: str = "cpu") -> LoadedPolicy:
    """A checkpoint directory (or a run directory: its latest checkpoint) ready to run."""
    ckpt = resolve_checkpoint(path)
    _, policy_cfg, data_cfg, raw = load_policy_configs(ckpt)
    meta = raw.get("dataset")
    if not isinstance(meta, dict) or "rate_hz" not in meta:
        raise CheckpointError(
            f"{ckpt}: config.json has no 'dataset' entry (rate_hz, frame_sizes); retrain or pass parts"
        )
    state = load_normalizer_state(ckpt)
    if state is None:
        raise CheckpointError(f"{ckpt}: no normalizer.safetensors")
    policy = make_policy(policy_cfg)
    policy.load_state_dict(load_weights(ckpt, ema=ema))
    policy.to(torch.device(device))
    sizes = {str(k): (int(v[0]), int(v[1])) for k, v in dict(meta.get("frame_sizes", {})).items()}
    lp = LoadedPolicy(policy, Normalizer.from_state_dict(state), data_cfg, float(meta["rate_hz"]), sizes)
    lp.source = str(ckpt)
    return lp


def set_action_steps(lp: LoadedPolicy, n: int | None) -> LoadedPolicy:
    """`lp` executing `n` of each chunk's predicted steps before the next chunk is asked for
    (receding-horizon replanning chosen at run time; None: as trained). Changes `lp` in place (its
    config is checked again: n must fit in the horizon) and returns it."""
    if n is not None:
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ValueError(f"executed action steps must be an int >= 1, got {n!r}")
        lp.policy.config = replace(lp.policy.config, n_action_steps=n)
    return lp


def warm_up(lp: LoadedPolicy) -> None:
    """One inference on dummy input, so the first closed-loop episode does not pay torch's start-up."""
    cfg = lp.policy.config
    obs: dict[str, torch.Tensor] = {"state": torch.zeros(1, cfg.n_obs_steps, cfg.state_dim)}
    for cam in cfg.cameras:
        obs["img_" + cam] = torch.zeros(1, cfg.n_obs_steps, 3, *cfg.image_size)
    with torch.no_grad():
        lp.policy.predict_action(obs)
