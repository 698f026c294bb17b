"""Data: windows over the SDK's zarr replay buffer, normalisation and augmentation.

`make_datasets(DataConfig(...))` gives (train, val, normalizer); items are
``{"obs": {"state": (n_obs, 12), "img_<cam>": (n_obs, 3, h, w)}, "action": (horizon, 12)}``.
"""

from tilde_policy.config.configuration_data import DataConfig
from tilde_policy.data.augment import center_crop, joint_noise, random_crop, random_rotate, rotate
from tilde_policy.data.dataset import ACTION_KEY, STATE_KEY, SequenceDataset, check_buffer, dataset_meta, make_datasets
from tilde_policy.data.normalizer import Normalizer, is_image_key
from tilde_policy.data.sampler import SequenceSampler, episode_windows, split_episodes, window_offsets

__all__ = [
    "ACTION_KEY",
    "STATE_KEY",
    "DataConfig",
    "Normalizer",
    "SequenceDataset",
    "SequenceSampler",
    "center_crop",
    "check_buffer",
    "dataset_meta",
    "episode_windows",
    "is_image_key",
    "joint_noise",
    "make_datasets",
    "random_crop",
    "random_rotate",
    "rotate",
    "split_episodes",
    "window_offsets",
]
