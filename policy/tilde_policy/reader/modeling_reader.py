"""A scene reader: the policy's own image backbone (ResNet18GN as DemoConfig builds it) with a small
regression head. Only the backbone is kept: the policy's encoder starts from it."""

from __future__ import annotations

import torch
from torch import nn

from tilde_policy.models.resnet import ResNet18GN


class SceneReader(nn.Module):
    """(N, 3, H, W) in [0, 1] -> (N, k) labels (scaled); images mapped to [-1, 1] as ObsEncoder does."""

    def __init__(self, backbone: ResNet18GN, n_labels: int, hidden: int) -> None:
        super().__init__()
        self.backbone = backbone
        self.head = nn.Sequential(nn.Linear(backbone.out_dim, hidden), nn.ReLU(), nn.Linear(hidden, n_labels))

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        out: torch.Tensor = self.head(self.backbone(images * 2.0 - 1.0))
        return out
