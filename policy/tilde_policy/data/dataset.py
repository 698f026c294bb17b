"""The torch Dataset over a zarr replay buffer, and `make_datasets`.

One item::

    {"obs": {"state": (n_obs, 12) float32 normalised,
             "img_<cam>": (n_obs, 3, h, w) float32 in [0, 1]},   # one per camera, (h, w) = image_size
     "action": (horizon, 12) float32 normalised}

At train: joint noise (mm, before normalisation) on the observed state, a rotation and a random crop per
camera (the same for all n_obs frames of the item); at eval: the centred crop only.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
from torch.utils.data import Dataset

from tilde_policy.config.configuration_data import DataConfig
from tilde_policy.data.augment import center_crop, joint_noise, random_crop, random_rotate
from tilde_policy.data.normalizer import Normalizer
from tilde_policy.data.sampler import SequenceSampler, split_episodes
from tilde_sdk.dataset import ReplayBuffer

STATE_KEY = "state"
ACTION_KEY = "action"

Batch = dict[str, Any]


def check_buffer(rb: ReplayBuffer, cfg: DataConfig) -> None:
    """Raises ValueError if the buffer lacks what `cfg` asks for."""
    keys = rb.keys()
    for k in (STATE_KEY, ACTION_KEY, *cfg.image_keys):
        if k not in keys:
            raise ValueError(f"{rb.path}: no data/{k} (has {keys}; cameras {rb.cameras})")
    for k in cfg.image_keys:
        shape = rb[k].shape
        if len(shape) != 4 or shape[-1] != 3:
            raise ValueError(f"{rb.path}: data/{k} should be (N, H, W, 3), is {shape}")
        h, w = cfg.image_size
        if h > shape[1] or w > shape[2]:
            raise ValueError(f"DataConfig.image_size {cfg.image_size} is larger than data/{k}'s {shape[1:3]}")
    if rb.n_episodes == 0:
        raise ValueError(f"{rb.path}: no episodes")


class SequenceDataset(Dataset[Batch]):
    """Windows of the given episodes of ``cfg.path``; `train` switches augmentation on."""

    def __init__(
        self,
        cfg: DataConfig,
        episodes: Sequence[int],
        normalizer: Normalizer,
        train: bool,
        buffer: ReplayBuffer | None = None,
    ) -> None:
        self.cfg = cfg
        self.train = train
        self.normalizer = normalizer
        self.episodes = tuple(int(e) for e in episodes)
        rb = buffer if buffer is not None else ReplayBuffer(cfg.path)
        check_buffer(rb, cfg)
        self.path = Path(cfg.path)
        self.sampler = SequenceSampler(
            rb.episode_ends, self.episodes, cfg.horizon, cfg.n_obs_steps, cfg.n_action_steps, cfg.downsample
        )
        # Low-dim arrays are small: keep them in memory. Images stay in zarr, opened per process (fork-safe).
        self.state: npt.NDArray[np.float32] = np.asarray(rb[STATE_KEY][:], dtype=np.float32)
        self.action: npt.NDArray[np.float32] = np.asarray(rb[ACTION_KEY][:], dtype=np.float32)
        self._rb: ReplayBuffer | None = rb
        self._pid = os.getpid()

    def __len__(self) -> int:
        return len(self.sampler)

    def _buffer(self) -> ReplayBuffer:
        if self._rb is None or self._pid != os.getpid():
            self._rb, self._pid = ReplayBuffer(self.path), os.getpid()
        return self._rb

    def __getstate__(self) -> dict[str, Any]:
        d = dict(self.__dict__)
        d["_rb"] = None
        return d

    def _frames(self, key: str, rows: npt.NDArray[np.int64]) -> torch.Tensor:
        uniq, inv = np.unique(rows, return_inverse=True)
        arr = self._buffer()[key]
        frames = np.stack([np.asarray(arr[int(r)]) for r in uniq])[inv]  # (n_obs, H, W, 3) uint8
        return torch.from_numpy(np.ascontiguousarray(frames)).permute(0, 3, 1, 2).to(torch.float32) / 255.0

    def __getitem__(self, i: int) -> Batch:
        cfg = self.cfg
        rows = self.sampler[i]
        obs_rows = rows[: cfg.n_obs_steps]
        state = torch.from_numpy(self.state[obs_rows])
        if self.train:
            state = joint_noise(state, cfg.joint_noise_mm)
        obs: dict[str, torch.Tensor] = {STATE_KEY: self.normalizer.normalize(STATE_KEY, state)}
        for key in cfg.image_keys:
            img = self._frames(key, obs_rows)
            if self.train:
                img = random_rotate(img, cfg.rotation_deg)
                img = random_crop(img, cfg.image_size) if cfg.random_crop else center_crop(img, cfg.image_size)
            else:
                img = center_crop(img, cfg.image_size)
            obs[key] = img.contiguous()
        action = self.normalizer.normalize(ACTION_KEY, torch.from_numpy(self.action[rows]))
        return {"obs": obs, "action": action}


def dataset_meta(cfg: DataConfig) -> dict[str, Any]:
    """What a runner needs of the buffer at deployment, stored in the checkpoint: the rate the
    buffer was built at (one step = downsample / rate_hz s) and each camera's stored frame size."""
    rb = ReplayBuffer(cfg.path)
    check_buffer(rb, cfg)
    return {
        "rate_hz": rb.rate_hz,
        "frame_sizes": {cam: [int(v) for v in rb["img_" + cam].shape[1:3]] for cam in cfg.cameras},
    }


def make_datasets(cfg: DataConfig) -> tuple[SequenceDataset, SequenceDataset, Normalizer]:
    """(train, val, normalizer): episodes split per `cfg`, the normaliser fitted on the train episodes' steps."""
    rb = ReplayBuffer(cfg.path)
    check_buffer(rb, cfg)
    train_eps, val_eps = split_episodes(rb.n_episodes, cfg.val_fraction, cfg.seed, cfg.val_episodes)
    rows = np.concatenate([np.arange(rb.episode_slice(e).start, rb.episode_slice(e).stop) for e in train_eps])
    normalizer = Normalizer().fit(
        {
            STATE_KEY: np.asarray(rb[STATE_KEY][:], dtype=np.float32)[rows],
            ACTION_KEY: np.asarray(rb[ACTION_KEY][:], dtype=np.float32)[rows],
        }
    )
    train = SequenceDataset(cfg, train_eps, normalizer, train=True, buffer=rb)
    val = SequenceDataset(cfg, val_eps, normalizer, train=False, buffer=rb)
    return train, val, normalizer
