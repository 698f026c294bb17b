"""ResNet18 with GroupNorm (C/16 groups) instead of BatchNorm, in plain torch (no torchvision),
pooled by a spatial softmax (Chi et al.; robomimic's SpatialSoftmax) or a global average."""

from __future__ import annotations

import torch
from torch import nn

from tilde_policy.config.configuration_models import resnet_group_count


def _norm(channels: int) -> nn.GroupNorm:
    return nn.GroupNorm(resnet_group_count(channels), channels)


class BasicBlock(nn.Module):
    def __init__(self, in_ch: int, out_ch: int, stride: int = 1) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(in_ch, out_ch, 3, stride=stride, padding=1, bias=False)
        self.norm1 = _norm(out_ch)
        self.conv2 = nn.Conv2d(out_ch, out_ch, 3, stride=1, padding=1, bias=False)
        self.norm2 = _norm(out_ch)
        self.relu = nn.ReLU(inplace=True)
        self.downsample: nn.Module = nn.Identity()
        if stride != 1 or in_ch != out_ch:
            self.downsample = nn.Sequential(nn.Conv2d(in_ch, out_ch, 1, stride=stride, bias=False), _norm(out_ch))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = self.relu(self.norm1(self.conv1(x)))
        out = self.norm2(self.conv2(out))
        identity: torch.Tensor = self.downsample(x)
        return torch.relu(out + identity)


class SpatialSoftmax(nn.Module):
    """(N, C, H, W) -> (N, 2K): a 1x1 conv to K keypoint maps, a softmax over each map, and
    the expected (x, y) in [-1, 1] of each keypoint."""

    def __init__(self, in_channels: int, num_keypoints: int) -> None:
        super().__init__()
        self.keypoints = nn.Conv2d(in_channels, num_keypoints, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        n, _, h, w = x.shape
        att = torch.softmax(self.keypoints(x).flatten(2), dim=-1)  # (N, K, H*W)
        ys = torch.linspace(-1.0, 1.0, h, device=x.device, dtype=x.dtype)
        xs = torch.linspace(-1.0, 1.0, w, device=x.device, dtype=x.dtype)
        grid_y, grid_x = torch.meshgrid(ys, xs, indexing="ij")
        ex = (att * grid_x.reshape(1, 1, -1)).sum(-1)
        ey = (att * grid_y.reshape(1, 1, -1)).sum(-1)
        return torch.stack((ex, ey), dim=-1).reshape(n, -1)


STEMS = ("imagenet", "small")


class ResNet18GN(nn.Module):
    """ResNet18 trunk + pool: (N, 3, H, W) -> (N, out_dim). out_dim is 2 * num_keypoints with
    the spatial softmax, else the last stage's channels: 8 * width (512 at width 64) with the
    "imagenet" stem, 4 * width with the "small" one (which drops the last stage)."""

    def __init__(
        self, width: int = 64, in_channels: int = 3, pool: str = "avg", num_keypoints: int = 32, stem: str = "imagenet"
    ) -> None:
        super().__init__()
        if pool not in ("avg", "spatial_softmax"):
            raise ValueError(f"pool must be 'avg' or 'spatial_softmax', got {pool!r}")
        if stem not in STEMS:
            raise ValueError(f"stem must be one of {STEMS}, got {stem!r}")
        # "imagenet": 7x7 stride 2, a max-pool and four stages, /32 overall (a 96x128 image ends as a
        # 3x4 map); "small": 3x3 stride 2, no pool, three stages, /8 overall, so a 48x64 image keeps a
        # 6x8 map for the spatial softmax to localise on (rather than 2x2), at about 1.6x the cost.
        mults = (1, 2, 4, 8) if stem == "imagenet" else (1, 2, 4)
        self.out_dim = mults[-1] * width if pool == "avg" else 2 * num_keypoints
        if stem == "imagenet":
            self.stem = nn.Sequential(
                nn.Conv2d(in_channels, width, 7, stride=2, padding=3, bias=False),
                _norm(width),
                nn.ReLU(inplace=True),
                nn.MaxPool2d(3, stride=2, padding=1),
            )
        else:
            self.stem = nn.Sequential(
                nn.Conv2d(in_channels, width, 3, stride=2, padding=1, bias=False), _norm(width), nn.ReLU(inplace=True)
            )
        stages: list[nn.Module] = []
        in_ch = width
        for i, mult in enumerate(mults):
            out_ch = width * mult
            stride = 1 if i == 0 else 2
            stages.append(nn.Sequential(BasicBlock(in_ch, out_ch, stride), BasicBlock(out_ch, out_ch)))
            in_ch = out_ch
        self.layers = nn.Sequential(*stages)
        self.pool: nn.Module = (
            nn.Sequential(nn.AdaptiveAvgPool2d(1), nn.Flatten(1))
            if pool == "avg"
            else SpatialSoftmax(in_ch, num_keypoints)
        )
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out: torch.Tensor = self.pool(self.layers(self.stem(x)))
        return out
