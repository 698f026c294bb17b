"""Feature statistics as LeRobot stores them (stats.json and the episodes' stats/ columns).

Each feature gets min, max, mean, std, count and the quantiles q01, q10, q50, q90,
q99, per dimension. Images get them per channel over values scaled to [0, 1],
shaped (3, 1, 1), from the frames LeRobot would sample, downsampled as LeRobot
does (lerobot/datasets/compute_stats.py: sample_indices, auto_downsample_height_width,
compute_episode_stats). Quantiles are exact here where LeRobot's come from a histogram.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

QUANTILES = {"q01": 0.01, "q10": 0.10, "q50": 0.50, "q90": 0.90, "q99": 0.99}
STAT_NAMES = ("min", "max", "mean", "std", "count", *QUANTILES)


def feature_stats(values: npt.NDArray[Any]) -> dict[str, npt.NDArray[Any]]:
    """Stats over axis 0 of (N,) or (N, D) values; (N,) gives shape-(1,) stats."""
    x = np.asarray(values, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    out: dict[str, npt.NDArray[Any]] = {
        "min": x.min(axis=0),
        "max": x.max(axis=0),
        "mean": x.mean(axis=0),
        "std": x.std(axis=0),
        "count": np.array([len(x)], dtype=np.int64),
    }
    for name, q in QUANTILES.items():
        out[name] = np.quantile(x, q, axis=0)
    return out


def image_stats(frames: npt.NDArray[np.uint8]) -> dict[str, npt.NDArray[Any]]:
    """Per-channel stats of (N, H, W, 3) uint8 frames, in [0, 1], shaped (3, 1, 1); count is N."""
    h, w = frames.shape[1:3]
    step = 1 if max(h, w) < 300 else int(max(h, w) / 150)  # LeRobot's auto_downsample_height_width
    pixels = frames[:, ::step, ::step].reshape(-1, frames.shape[-1]).astype(np.float64) / 255.0
    stats = feature_stats(pixels)
    out = {k: v.reshape(-1, 1, 1) for k, v in stats.items() if k != "count"}
    out["count"] = np.array([len(frames)], dtype=np.int64)
    return out


def to_json(stats: dict[str, npt.NDArray[Any]]) -> dict[str, Any]:
    return {k: v.tolist() for k, v in stats.items()}


def sample_rows(n: int) -> npt.NDArray[np.int64]:
    """The frames of an n-frame episode that LeRobot reads for image stats (its sample_indices):
    every frame up to 100, then n**0.75 of them (at least 100, at most 10000), evenly spread."""
    count = n if n < 100 else max(100, min(int(n**0.75), 10_000))
    return np.round(np.linspace(0, n - 1, count)).astype(np.int64)


def aggregate(parts: list[dict[str, npt.NDArray[Any]]]) -> dict[str, npt.NDArray[Any]]:
    """Stats of the union from stats of the parts: exact for min, max, mean, std and
    count; quantiles are the count-weighted mean of the parts' (as LeRobot does)."""
    counts = np.array([int(p["count"][0]) for p in parts], dtype=np.float64)
    w = counts / counts.sum()
    shape = (len(parts),) + (1,) * parts[0]["mean"].ndim
    means = np.stack([p["mean"] for p in parts])
    mean = (means * w.reshape(shape)).sum(axis=0)
    var = sum(wi * (p["std"] ** 2 + (p["mean"] - mean) ** 2) for wi, p in zip(w, parts, strict=True))
    out: dict[str, npt.NDArray[Any]] = {
        "min": np.min(np.stack([p["min"] for p in parts]), axis=0),
        "max": np.max(np.stack([p["max"] for p in parts]), axis=0),
        "mean": mean,
        "std": np.sqrt(np.asarray(var)),
        "count": np.array([int(counts.sum())], dtype=np.int64),
    }
    for name in QUANTILES:
        out[name] = (np.stack([p[name] for p in parts]) * w.reshape(shape)).sum(axis=0)
    return out
