"""Export to LeRobotDataset v3.0, read back with pyarrow and PyAV.

The replay buffer comes from synthetic episodes (test_dataset_build.write_episode)
of two tasks; every check compares the export with the buffer it came from. The
layout checks are what LeRobot 0.6.1 itself writes (file:line in lerobot/datasets/);
integrations/lerobot/tests/test_merge.py checks the same against the real LeRobot
(`make lerobot-test`).
"""

from __future__ import annotations

import json
from pathlib import Path

import av
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from test_dataset_build import write_episode
from test_recorder import read_stripes

from tilde_sdk.dataset import BuildConfig, LeRobotExportConfig, ReplayBuffer, build_replay_buffer, export_lerobot
from tilde_sdk.dataset.stats import STAT_NAMES, image_stats, sample_rows

CAM = "observation.images.wrist"
FEATURES = ["observation.state", "action", CAM, "timestamp", "frame_index", "episode_index", "index", "task_index"]
# video_utils.py:1201-1224 get_video_info (stream keys, has_audio, then the encoder's VideoEncoderConfig
# fields as video.<name>); is_depth_map replaced video.is_depth_map (dataset_metadata.py:720-726), and
# aggregate_datasets refuses features whose info differs outside the encoder's keys (feature_utils.py:125).
VIDEO_INFO = {
    "video.height": 48, "video.width": 64, "video.codec": "h264", "video.pix_fmt": "yuv420p", "video.fps": 20,
    "video.channels": 3, "has_audio": False, "video.g": 2, "video.crf": 18, "video.preset": "medium",
    "video.fast_decode": 0, "video.video_backend": "pyav", "video.extra_options": {}, "is_depth_map": False,
}  # fmt: skip


@pytest.fixture
def buffer(tmp_path: Path) -> ReplayBuffer:
    root = tmp_path / "rec"
    for i, (task, duration) in enumerate([("stack", 2.0), ("unstack", 1.5), ("stack", 1.0)]):
        write_episode(root, i, seed=i, duration=duration, task=task)
    build_replay_buffer(root, tmp_path / "b.zarr", BuildConfig(rate_hz=20.0))
    return ReplayBuffer(tmp_path / "b.zarr")


def test_export_reads_back_frame_for_frame(tmp_path: Path, buffer: ReplayBuffer) -> None:
    out = export_lerobot(buffer, tmp_path / "lerobot")
    n, lengths = buffer.n_steps, buffer.episode_lengths
    starts = buffer.episode_ends - lengths

    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 20
    assert list(info) == [  # DatasetInfo's fields (utils.py:115-143); file sizes as utils.py:88-90
        "codebase_version", "fps", "features", "total_episodes", "total_frames", "total_tasks", "chunks_size",
        "data_files_size_in_mb", "video_files_size_in_mb", "data_path", "video_path", "robot_type", "splits",
    ]  # fmt: skip
    assert (info["chunks_size"], info["data_files_size_in_mb"], info["video_files_size_in_mb"]) == (1000, 100, 200)
    assert (info["total_episodes"], info["total_frames"], info["total_tasks"]) == (3, n, 2)
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    assert info["video_path"] == "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
    feats = info["features"]
    assert list(feats) == FEATURES  # the dataset's own, then DEFAULT_FEATURES (dataset_metadata.py:834)
    assert feats["observation.state"]["shape"] == [12] and len(feats["observation.state"]["names"]) == 12
    assert feats["action"]["dtype"] == "float32" and feats["timestamp"] == {
        "dtype": "float32",
        "shape": [1],
        "names": None,
    }
    assert feats[CAM]["dtype"] == "video" and feats[CAM]["shape"] == [48, 64, 3]
    assert feats[CAM]["info"] == VIDEO_INFO and list(feats[CAM]["info"]) == list(VIDEO_INFO)

    data_file = pq.ParquetFile(out / "data" / "chunk-000" / "file-000.parquet")
    data = data_file.read()
    # Columns in features order, a row group per episode (dataset_writer.py:441-492: one write per episode).
    assert data.column_names == [k for k in FEATURES if k != CAM]
    rows = [data_file.metadata.row_group(i).num_rows for i in range(data_file.num_row_groups)]
    assert rows == lengths.tolist()
    assert data.schema.field("observation.state").type == pa.list_(pa.float32(), 12)
    np.testing.assert_array_equal(
        np.stack(data["observation.state"].to_numpy(zero_copy_only=False)), buffer["state"][:]
    )
    np.testing.assert_array_equal(np.stack(data["action"].to_numpy(zero_copy_only=False)), buffer["action"][:])
    assert data["index"].to_pylist() == list(range(n))
    frame_index = np.concatenate([np.arange(k) for k in lengths])
    assert data["frame_index"].to_pylist() == frame_index.tolist()
    assert data["episode_index"].to_pylist() == np.repeat([0, 1, 2], lengths).tolist()
    assert data["task_index"].to_pylist() == np.repeat([0, 1, 0], lengths).tolist()
    np.testing.assert_allclose(data["timestamp"].to_numpy(), frame_index / 20.0, rtol=1e-6)

    tasks = pq.read_table(out / "meta" / "tasks.parquet")
    assert tasks.to_pydict() == {"task_index": [0, 1], "task": ["stack", "unstack"]}
    assert json.loads(tasks.schema.metadata[b"pandas"])["index_columns"] == ["task"]

    eps_table = pq.read_table(out / "meta" / "episodes" / "chunk-000" / "file-000.parquet")
    stat_cols = [f"stats/{k}/{s}" for k in FEATURES for s in STAT_NAMES]
    assert eps_table.column_names[-len(stat_cols) - 2 :] == [
        *stat_cols, "meta/episodes/chunk_index", "meta/episodes/file_index"
    ]  # fmt: skip
    # Each stat as stat.tolist() of its array (dataset_metadata.py:163-169): images per channel, (3, 1, 1)
    # (compute_stats.py:522-542), vectors (D,), scalars (1,) (compute_stats.py:529), count (1,) int64.
    double = pa.float64()
    assert eps_table.schema.field(f"stats/{CAM}/mean").type == pa.list_(pa.list_(pa.list_(double)))
    assert eps_table.schema.field(f"stats/{CAM}/count").type == pa.list_(pa.int64())
    assert eps_table.schema.field("stats/observation.state/q01").type == pa.list_(double)
    eps = eps_table.to_pydict()
    assert eps["episode_index"] == [0, 1, 2] and eps["tasks"] == [["stack"], ["unstack"], ["stack"]]
    assert eps["length"] == lengths.tolist() and eps["dataset_from_index"] == starts.tolist()
    assert eps["dataset_to_index"] == buffer.episode_ends.tolist() and eps["data/file_index"] == [0, 0, 0]
    np.testing.assert_allclose(eps[f"videos/{CAM}/from_timestamp"], starts / 20.0)
    np.testing.assert_allclose(eps[f"videos/{CAM}/to_timestamp"], buffer.episode_ends / 20.0)
    state1 = np.asarray(buffer["state"][starts[1] : buffer.episode_ends[1]])
    np.testing.assert_allclose(eps["stats/observation.state/mean"][1], state1.mean(axis=0), rtol=1e-5)
    assert eps["stats/observation.state/count"][1] == [lengths[1]]
    for i in range(3):
        ep_images = np.asarray(buffer["img_wrist"][starts[i] : buffer.episode_ends[i]], dtype=np.float64) / 255
        for stat in STAT_NAMES:
            shape = (1,) if stat == "count" else (3, 1, 1)
            assert np.shape(eps[f"stats/{CAM}/{stat}"][i]) == shape
            assert np.shape(eps[f"stats/timestamp/{stat}"][i]) == (1,)
        np.testing.assert_allclose(np.ravel(eps[f"stats/{CAM}/mean"][i]), ep_images.mean(axis=(0, 1, 2)))
        assert eps[f"stats/{CAM}/count"][i] == [lengths[i]]  # under 100 frames: LeRobot samples each one
        assert 0 <= np.min(eps[f"stats/{CAM}/min"][i]) <= np.max(eps[f"stats/{CAM}/max"][i]) <= 1

    stats = json.loads((out / "meta" / "stats.json").read_text())
    np.testing.assert_allclose(stats["action"]["max"], np.asarray(buffer["action"][:]).max(axis=0), rtol=1e-6)
    assert np.asarray(stats[CAM]["mean"]).shape == (3, 1, 1) and stats[CAM]["count"] == [n]
    assert list(stats) == FEATURES

    images = np.asarray(buffer["img_wrist"][:], dtype=np.uint8)
    with av.open(str(out / "videos" / CAM / "chunk-000" / "file-000.mp4")) as container:
        stream = container.streams.video[0]
        assert stream.codec_context.name == "h264" and stream.codec_context.pix_fmt == "yuv420p"
        frames = list(container.decode(stream))
    assert len(frames) == n
    for i, frame in enumerate(frames):
        assert frame.time == pytest.approx(i / 20.0, abs=1e-3)
        rgb = np.asarray(frame.to_ndarray(format="rgb24"), dtype=np.uint8)
        assert rgb.shape == (48, 64, 3) and read_stripes(rgb) == read_stripes(images[i])
        assert np.abs(rgb.astype(int) - images[i]).mean() < 6, f"frame {i} differs from the buffer"


def test_export_refuses_what_lerobot_cannot_hold(tmp_path: Path, buffer: ReplayBuffer) -> None:
    export_lerobot(buffer, tmp_path / "lerobot")
    with pytest.raises(FileExistsError):
        export_lerobot(buffer, tmp_path / "lerobot")
    export_lerobot(buffer, tmp_path / "lerobot", LeRobotExportConfig(overwrite=True))
    build_replay_buffer(tmp_path / "rec", tmp_path / "odd.zarr", BuildConfig(rate_hz=12.5))
    with pytest.raises(ValueError, match="whole-number fps"):
        export_lerobot(tmp_path / "odd.zarr", tmp_path / "odd")
    assert not (tmp_path / "odd").exists() and not (tmp_path / "odd.partial").exists()


def test_image_stats_sample_and_downsample_as_lerobot() -> None:
    # compute_stats.py:203-225: every frame up to 100, then n**0.75 (its docstring: 177 at 1000, 299 at
    # 2000, 1681 at 20000), evenly spread from the first frame to the last.
    assert sample_rows(60).tolist() == list(range(60)) and len(sample_rows(150)) == 100
    for n, count in ((1000, 177), (2000, 299), (20000, 1681), (10**6, 10000)):
        rows = sample_rows(n)
        assert len(rows) == count and rows[0] == 0 and rows[-1] == n - 1
    # compute_stats.py:228-236: frames of 300 pixels or more lose all but every (size // 150)th
    # row and column; odd rows and columns white, so only the kept ones show black.
    grid = np.zeros((2, 240, 320, 3), np.uint8)
    grid[:, 1::2] = grid[:, :, 1::2] = 255
    assert image_stats(grid)["max"].ravel().tolist() == [0.0, 0.0, 0.0]
    small = grid[:, :48, :64]
    stats = image_stats(small)
    assert stats["max"].shape == (3, 1, 1) and stats["max"].ravel().tolist() == [1.0, 1.0, 1.0]
    assert stats["count"].tolist() == [2]
