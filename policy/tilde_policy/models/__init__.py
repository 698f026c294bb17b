"""Policies (Diffusion, BC, IBC) and their building blocks; ``make_policy(cfg)`` picks by config type."""

from __future__ import annotations

from tilde_policy.config.configuration_models import BCConfig, ConsistencyConfig, DiffusionConfig, IBCConfig
from tilde_policy.models.base import Policy
from tilde_policy.models.ema import EMAModel
from tilde_policy.models.encoder import ObsEncoder
from tilde_policy.models.modeling_bc import BCPolicy
from tilde_policy.models.modeling_consistency import ConsistencyPolicy
from tilde_policy.models.modeling_diffusion import DiffusionPolicy
from tilde_policy.models.modeling_ibc import IBCPolicy
from tilde_policy.models.resnet import ResNet18GN
from tilde_policy.models.scheduler import NoiseScheduler
from tilde_policy.models.unet1d import ConditionalUnet1D

__all__ = [
    "BCPolicy",
    "ConditionalUnet1D",
    "ConsistencyPolicy",
    "DiffusionPolicy",
    "EMAModel",
    "IBCPolicy",
    "NoiseScheduler",
    "ObsEncoder",
    "Policy",
    "ResNet18GN",
    "make_policy",
]


def make_policy(cfg: DiffusionConfig | BCConfig | IBCConfig) -> Policy:
    """Build the policy for a model config (returns an ``nn.Module`` subclass, see ``Policy``)."""
    if isinstance(cfg, ConsistencyConfig):  # before DiffusionConfig: it is one
        return ConsistencyPolicy(cfg)
    if isinstance(cfg, DiffusionConfig):
        return DiffusionPolicy(cfg)
    if isinstance(cfg, BCConfig):
        return BCPolicy(cfg)
    if isinstance(cfg, IBCConfig):
        return IBCPolicy(cfg)
    raise TypeError(f"unknown model config type {type(cfg).__name__}")
