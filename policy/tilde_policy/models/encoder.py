"""Observation encoder: one ResNet18-GN per camera + joint state, over n_obs_steps -> global condition."""

from __future__ import annotations

import torch
from torch import nn

from tilde_policy.config.configuration_models import PolicyConfig
from tilde_policy.models.resnet import ResNet18GN


def image_backbone(config: PolicyConfig) -> ResNet18GN:
    """One camera's backbone as the policy builds it (a scene reader pretrains the same)."""
    return ResNet18GN(
        config.encoder_width, pool=config.pool, num_keypoints=config.num_keypoints, stem=config.encoder_stem
    )


class ObsEncoder(nn.Module):
    """obs {"state": (B, n, state_dim), "img_<cam>": (B, n, 3, H, W) in [0, 1]} -> (B, out_dim).

    Only the first ``n_obs_steps`` steps are used (longer sequences are cut). Images are mapped
    from [0, 1] to [-1, 1] here. Per step: [cam features..., state]; steps are concatenated.
    """

    def __init__(self, config: PolicyConfig) -> None:
        super().__init__()
        self.cameras = config.cameras
        self.n_obs_steps = config.n_obs_steps
        self.state_dim = config.state_dim
        self.backbones = nn.ModuleDict({cam: image_backbone(config) for cam in config.cameras})
        self.out_dim = config.obs_feature_dim

    def _steps(self, x: torch.Tensor, key: str) -> torch.Tensor:
        if x.shape[1] < self.n_obs_steps:
            raise ValueError(f"obs[{key!r}] has {x.shape[1]} steps, need n_obs_steps={self.n_obs_steps}")
        return x[:, : self.n_obs_steps]

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        if "state" not in obs:
            raise KeyError("obs must contain 'state' of shape (B, n_obs_steps, state_dim)")
        state = obs["state"]
        if state.dim() != 3 or state.shape[-1] != self.state_dim:
            raise ValueError(f"obs['state'] must be (B, n_obs, {self.state_dim}), got {tuple(state.shape)}")
        state = self._steps(state, "state")
        b, n = state.shape[:2]
        feats: list[torch.Tensor] = []
        for cam in self.cameras:
            key = f"img_{cam}"
            if key not in obs:
                raise KeyError(f"obs is missing {key!r} (cameras={self.cameras})")
            img = obs[key]
            if img.dim() != 5 or img.shape[2] != 3:
                raise ValueError(f"obs[{key!r}] must be (B, n_obs, 3, H, W), got {tuple(img.shape)}")
            img = self._steps(img, key).reshape(b * n, *img.shape[2:])
            feats.append(self.backbones[cam](img * 2.0 - 1.0).view(b, n, -1))
        feats.append(state)
        return torch.cat(feats, dim=-1).reshape(b, -1)
