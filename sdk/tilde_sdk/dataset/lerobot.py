"""Replay buffer -> LeRobotDataset v3.0 (the layout LeRobot's loader reads).

    meta/info.json                       codebase_version "v3.0", fps, features
    meta/stats.json                      per-feature stats (stats.py)
    meta/tasks.parquet                   task (the pandas index) -> task_index
    meta/episodes/chunk-000/file-000.parquet   one row per episode: length, tasks,
                                         dataset_from/to_index, file indices, video
                                         from/to timestamps, stats/<feature>/<stat>
    data/chunk-000/file-000.parquet      one row per frame (a row group per episode):
                                         observation.state, action, timestamp,
                                         frame_index, episode_index, index, task_index
    videos/observation.images.<cam>/chunk-000/file-000.mp4   every episode, in order

Everything is laid out as LeRobot 0.6.1 writes it (LeRobotDataset.create, add_frame,
save_episode), so that LeRobot can merge an export with datasets it wrote itself:
the same columns, types and stats shapes, the same video info keys. The export
writes a single chunk and file per kind, whatever its size: LeRobot finds each
episode through its episodes row. Frames are the replay buffer's ticks, so fps is
its build rate (which must be a whole number).
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.parquet as pq

from . import stats as st
from .replay_buffer import ReplayBuffer
from .video import CODEC, PIX_FMT, PRESET, Mp4Writer

CODEBASE_VERSION = "v3.0"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
JOINT_NAMES = [f"finger{f}_joint{j}" for f in range(4) for j in range(3)]
INDEX_FEATURES = {
    "timestamp": "float32",
    "frame_index": "int64",
    "episode_index": "int64",
    "index": "int64",
    "task_index": "int64",
}


@dataclass(frozen=True)
class LeRobotExportConfig:
    robot_type: str = "tilde_deltahand"
    crf: int = 18  # H.264 quality: lower is better and bigger
    gop: int = 2
    overwrite: bool = False


def _fps(rate_hz: float) -> int:
    fps = round(rate_hz)
    if fps <= 0 or abs(rate_hz - fps) > 1e-9:
        raise ValueError(f"LeRobot needs a whole-number fps; the replay buffer was built at {rate_hz} Hz")
    return fps


def _vectors(values: npt.NDArray[Any]) -> pa.Array:
    flat = pa.array(np.ascontiguousarray(values, dtype=np.float32).reshape(-1))
    return pa.FixedSizeListArray.from_arrays(flat, values.shape[1])


def _tasks_table(tasks: Sequence[str]) -> pa.Table:
    """tasks.parquet as pandas writes a DataFrame indexed by task (LeRobot reads it with pandas)."""
    table = pa.table(
        {"task_index": pa.array(range(len(tasks)), pa.int64()), "task": pa.array(list(tasks), pa.string())}
    )
    pandas_meta = {
        "index_columns": ["task"],
        "column_indexes": [
            {
                "name": None,
                "field_name": None,
                "pandas_type": "unicode",
                "numpy_type": "object",
                "metadata": {"encoding": "UTF-8"},
            }
        ],
        "columns": [
            {
                "name": "task_index",
                "field_name": "task_index",
                "pandas_type": "int64",
                "numpy_type": "int64",
                "metadata": None,
            },
            {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": None},
        ],
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.3",
    }
    return table.replace_schema_metadata({b"pandas": json.dumps(pandas_meta).encode()})


def _video_info(fps: int, h: int, w: int, c: int, cfg: LeRobotExportConfig) -> dict[str, Any]:
    """A video feature's info as LeRobot writes it: get_video_info (lerobot/datasets/video_utils.py)
    probes the stream, then adds the encoder's settings (VideoEncoderConfig's fields as video.<name>)
    and is_depth_map, which replaced the legacy video.is_depth_map. aggregate_datasets refuses to
    merge features whose info differs outside the encoder's keys."""
    return {
        "video.height": h,
        "video.width": w,
        "video.codec": CODEC,
        "video.pix_fmt": PIX_FMT,
        "video.fps": fps,
        "video.channels": c,
        "has_audio": False,
        "video.g": cfg.gop,
        "video.crf": cfg.crf,
        "video.preset": PRESET,
        "video.fast_decode": 0,
        "video.video_backend": "pyav",
        "video.extra_options": {},
        "is_depth_map": False,
    }


def _features(fps: int, cams: dict[str, tuple[int, int, int]], cfg: LeRobotExportConfig) -> dict[str, Any]:
    """info.json's features, in LeRobot's order: the dataset's own, then its index features."""
    features: dict[str, Any] = {
        "observation.state": {"dtype": "float32", "shape": [12], "names": JOINT_NAMES},
        "action": {"dtype": "float32", "shape": [12], "names": JOINT_NAMES},
    }
    for cam, (h, w, c) in cams.items():
        features[_video_key(cam)] = {
            "dtype": "video",
            "shape": [h, w, c],
            "names": ["height", "width", "channels"],
            "info": _video_info(fps, h, w, c, cfg),
        }
    for name, dtype in INDEX_FEATURES.items():
        features[name] = {"dtype": dtype, "shape": [1], "names": None}
    return features


def _nested_list(kind: pa.DataType, ndim: int) -> pa.DataType:
    for _ in range(ndim):
        kind = pa.list_(kind)
    return kind


def _video_key(cam: str) -> str:
    return f"observation.images.{cam}"


Stats = dict[str, npt.NDArray[Any]]


class _Export:
    def __init__(self, rb: ReplayBuffer, root: Path, cfg: LeRobotExportConfig) -> None:
        self.rb, self.root, self.cfg = rb, root, cfg
        self.fps = _fps(rb.rate_hz)
        self.lengths = rb.episode_lengths
        self.starts = rb.episode_ends - self.lengths
        self.ep_tasks = [str(rb.episode_meta(i).get("task", "")) for i in range(rb.n_episodes)]
        self.tasks = list(dict.fromkeys(self.ep_tasks))
        self.ep_stats: list[dict[str, Stats]] = [{} for _ in range(rb.n_episodes)]
        self.cams: dict[str, tuple[int, int, int]] = {}

    def _path(self, template: str, **keys: str) -> Path:
        path = self.root / template.format(chunk_index=0, file_index=0, **keys)
        path.parent.mkdir(parents=True, exist_ok=True)
        return path

    def frames(self) -> dict[str, npt.NDArray[Any]]:
        """data/chunk-000/file-000.parquet; returns its columns for the stats."""
        rb, lengths = self.rb, self.lengths
        task_of_ep = np.array([self.tasks.index(t) for t in self.ep_tasks], dtype=np.int64)
        cols: dict[str, npt.NDArray[Any]] = {
            "observation.state": np.asarray(rb["state"][:], dtype=np.float32),
            "action": np.asarray(rb["action"][:], dtype=np.float32),
            "timestamp": np.concatenate([np.arange(n) / self.fps for n in lengths]).astype(np.float32),
            "frame_index": np.concatenate([np.arange(n) for n in lengths]).astype(np.int64),
            "episode_index": np.repeat(np.arange(rb.n_episodes, dtype=np.int64), lengths),
            "index": np.arange(rb.n_steps, dtype=np.int64),
            "task_index": np.repeat(task_of_ep, lengths),
        }
        table = pa.table({k: _vectors(v) if v.ndim == 2 else pa.array(v) for k, v in cols.items()})
        # A row group per episode, as LeRobot's writer leaves them (one write per save_episode).
        with pq.ParquetWriter(self._path(DATA_PATH), table.schema) as writer:
            for lo, n in zip(self.starts, lengths, strict=True):
                writer.write_table(table.slice(int(lo), int(n)))
        for i, (lo, n) in enumerate(zip(self.starts, lengths, strict=True)):
            self.ep_stats[i] = {k: st.feature_stats(v[lo : lo + n]) for k, v in cols.items()}
        return cols

    def videos(self) -> None:
        """One MP4 per camera holding every episode in order; image stats per episode."""
        rb, cfg = self.rb, self.cfg
        for cam in rb.cameras:
            images = rb["img_" + cam]
            h, w, c = (int(x) for x in images.shape[1:])
            self.cams[cam] = (h, w, c)
            path = self._path(VIDEO_PATH, video_key=_video_key(cam))
            with Mp4Writer(path, self.fps, w, h, crf=cfg.crf, gop=cfg.gop) as mp4:
                for i in range(rb.n_episodes):
                    sl = rb.episode_slice(i)
                    for lo in range(sl.start, sl.stop, 256):
                        for frame in np.asarray(images[lo : min(lo + 256, sl.stop)]):
                            mp4.write(frame)
                    rows = st.sample_rows(int(self.lengths[i])) + sl.start
                    sample = np.asarray(images.get_orthogonal_selection((rows,)), dtype=np.uint8)
                    self.ep_stats[i][_video_key(cam)] = st.image_stats(sample)

    def episodes(self) -> None:
        rb, n = self.rb, self.rb.n_episodes
        zeros = pa.array([0] * n, pa.int64())
        cols: dict[str, pa.Array] = {
            "episode_index": pa.array(range(n), pa.int64()),
            "tasks": pa.array([[t] for t in self.ep_tasks], pa.list_(pa.string())),
            "length": pa.array(self.lengths.astype(np.int64)),
            "data/chunk_index": zeros,
            "data/file_index": zeros,
            "dataset_from_index": pa.array(self.starts.astype(np.int64)),
            "dataset_to_index": pa.array(rb.episode_ends.astype(np.int64)),
        }
        for cam in self.cams:
            key = f"videos/{_video_key(cam)}"
            cols[f"{key}/chunk_index"] = zeros
            cols[f"{key}/file_index"] = zeros
            cols[f"{key}/from_timestamp"] = pa.array(self.starts / self.fps, pa.float64())
            cols[f"{key}/to_timestamp"] = pa.array(rb.episode_ends / self.fps, pa.float64())
        # Each stat keeps its shape, (3, 1, 1) for images: LeRobot's save_episode stores
        # stat.tolist() (dataset_metadata.py, _flush_metadata_buffer), and pandas cannot
        # concatenate a flat column with a nested one when LeRobot merges.
        for feature in _features(self.fps, self.cams, self.cfg):
            for stat in st.STAT_NAMES:
                values = [np.asarray(s[feature][stat]) for s in self.ep_stats]
                kind = _nested_list(pa.int64() if stat == "count" else pa.float64(), values[0].ndim)
                cols[f"stats/{feature}/{stat}"] = pa.array([v.tolist() for v in values], kind)
        cols["meta/episodes/chunk_index"] = zeros
        cols["meta/episodes/file_index"] = zeros
        pq.write_table(pa.table(cols), self._path(EPISODES_PATH))
        pq.write_table(_tasks_table(self.tasks), self._path("meta/tasks.parquet"))

    def meta(self, cols: dict[str, npt.NDArray[Any]]) -> None:
        features = _features(self.fps, self.cams, self.cfg)
        stats: dict[str, Any] = {}
        for key in features:
            if key in cols:
                stats[key] = st.to_json(st.feature_stats(cols[key]))
            else:
                stats[key] = st.to_json(st.aggregate([s[key] for s in self.ep_stats]))
        self._path("meta/stats.json").write_text(json.dumps(stats, indent=4))
        rb = self.rb
        info = {  # LeRobot's DatasetInfo, its keys in its order (lerobot/datasets/utils.py)
            "codebase_version": CODEBASE_VERSION,
            "fps": self.fps,
            "features": features,
            "total_episodes": rb.n_episodes,
            "total_frames": rb.n_steps,
            "total_tasks": len(self.tasks),
            "chunks_size": 1000,
            "data_files_size_in_mb": 100,
            "video_files_size_in_mb": 200,
            "data_path": DATA_PATH,
            "video_path": VIDEO_PATH if self.cams else None,
            "robot_type": self.cfg.robot_type,
            "splits": {"train": f"0:{rb.n_episodes}"},
        }
        self._path("meta/info.json").write_text(json.dumps(info, indent=4))


def export_lerobot(
    buffer: ReplayBuffer | str | Path, out: str | Path, config: LeRobotExportConfig | None = None
) -> Path:
    """Writes the LeRobotDataset v3.0 folder `out` from a replay buffer; returns it."""
    cfg = config or LeRobotExportConfig()
    rb = buffer if isinstance(buffer, ReplayBuffer) else ReplayBuffer(buffer)
    if rb.n_episodes == 0:
        raise ValueError(f"{rb.path} holds no episode")
    out = Path(out)
    if out.exists() and not cfg.overwrite:
        raise FileExistsError(f"{out} exists; set overwrite to replace it")
    partial = out.with_name(out.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)
    job = _Export(rb, partial, cfg)
    cols = job.frames()
    job.videos()
    job.episodes()
    job.meta(cols)
    if out.exists():
        shutil.rmtree(out)
    partial.rename(out)
    return out
