"""Datasets from recordings: the synchronised zarr replay buffer (Diffusion Policy's
layout), its loader, and export to LeRobotDataset v3.0.

See docs/recording-and-datasets.md.
"""

from .build import BuildConfig, BuildReport, build_replay_buffer, write_replay_buffer
from .images import resize_frame
from .lerobot import LeRobotExportConfig, export_lerobot
from .replay_buffer import ReplayBuffer
from .sync import hold_indices, tick_times

__all__ = [
    "BuildConfig",
    "BuildReport",
    "LeRobotExportConfig",
    "ReplayBuffer",
    "build_replay_buffer",
    "export_lerobot",
    "hold_indices",
    "resize_frame",
    "tick_times",
    "write_replay_buffer",
]
