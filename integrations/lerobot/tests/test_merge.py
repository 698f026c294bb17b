"""Tilde's LeRobot v3.0 export against the real LeRobot (`make lerobot-test`, not part of `make test`).

Three datasets, built fresh in a temporary folder:
  tilde   the SDK's export of three synthetic episodes (make_tilde_dataset.py, run by the
          project's venv with this checkout's sdk/ first on its path);
  native  two episodes LeRobot writes itself (LeRobotDataset.create, add_frame, save_episode)
          with the same features and H.264 encoder, values in other ranges than Tilde's;
  edited  the Tilde export with episode 1 deleted by `lerobot-edit-dataset`.
Each pair is merged both ways, with `aggregate_datasets` and with `lerobot-edit-dataset
--operation.type merge`; the result is loaded with LeRobotDataset and checked: counts, finite
stats that are the union of the parts' (min of the mins, count-weighted mean), and frames
(state, task, the decoded image) equal to the parts' own.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch
from lerobot.configs.video import RGBEncoderConfig
from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata, aggregate_datasets
from lerobot.datasets.feature_utils import features_equal_for_merge

REPO = Path(__file__).resolve().parents[3]
TILDE_PY = Path(os.environ.get("TILDE_PY", str(REPO / ".venv" / "bin" / "python")))
EDIT_CLI = Path(sys.executable).parent / "lerobot-edit-dataset"
EPISODES_FILE = "meta/episodes/chunk-000/file-000.parquet"
INDEX_KEYS = ("timestamp", "frame_index", "episode_index", "index", "task_index")
CAM = "observation.images.wrist"
BACKEND = "pyav"  # torchcodec needs the system's FFmpeg libraries, which a machine need not have


def _env() -> dict[str, str]:
    # Nothing from the Hub: every dataset is local (LeRobot's own cache stays out of ~).
    return {**os.environ, "HF_HUB_OFFLINE": "1", "HF_LEROBOT_HOME": os.environ["HF_LEROBOT_HOME"]}


def _repo_id(root: Path) -> str:
    return f"local/{root.name}"


def _edit(*args: str) -> None:
    subprocess.run([str(EDIT_CLI), *args], check=True, env=_env())


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("lerobot")
    os.environ["HF_LEROBOT_HOME"] = str(path / "hf_home")
    os.environ["HF_HUB_OFFLINE"] = "1"
    return path


@pytest.fixture(scope="module")
def tilde(work: Path) -> Path:
    out = work / "tilde"
    pythonpath = os.pathsep.join(p for p in (str(REPO / "sdk"), os.environ.get("PYTHONPATH", "")) if p)
    script = REPO / "integrations" / "lerobot" / "tests" / "make_tilde_dataset.py"
    subprocess.run([str(TILDE_PY), str(script), str(out)], check=True, env={**_env(), "PYTHONPATH": pythonpath})
    return out


@pytest.fixture(scope="module")
def native(work: Path, tilde: Path) -> Path:
    """Two episodes written by LeRobot, with the Tilde export's features, fps and robot type."""
    info = json.loads((tilde / "meta" / "info.json").read_text())
    features = {
        k: {f: v[f] for f in ("dtype", "shape", "names")} for k, v in info["features"].items() if k not in INDEX_KEYS
    }
    out = work / "native"
    encoder = RGBEncoderConfig(vcodec="h264", pix_fmt="yuv420p", g=2, crf=18, preset="medium")
    ds = LeRobotDataset.create(
        _repo_id(out),
        info["fps"],
        features,
        root=out,
        robot_type=info["robot_type"],
        rgb_encoder=encoder,
        video_backend=BACKEND,
    )
    rng = np.random.default_rng(7)
    h, w, _ = features[CAM]["shape"]
    for task, n in (("pour", 30), ("stack", 25)):  # "stack" is one of Tilde's tasks too
        for _ in range(n):
            image = rng.integers(0, 256, (h, w, 3)) * np.array([0.5, 0.8, 1.0]) + np.array([100, 30, 0])
            ds.add_frame(
                {
                    "observation.state": rng.normal(5.0, 2.0, 12).astype(np.float32),
                    "action": rng.normal(-3.0, 1.0, 12).astype(np.float32),
                    CAM: image.clip(0, 255).astype(np.uint8),
                    "task": task,
                }
            )
        ds.save_episode()
    ds.finalize()
    return out


@pytest.fixture(scope="module")
def edited(work: Path, tilde: Path) -> Path:
    """The Tilde export as LeRobot rewrites it: episode 1 deleted."""
    out = work / "edited"
    _edit(
        "--repo_id", _repo_id(tilde), "--root", str(tilde), "--new_repo_id", _repo_id(out), "--new_root", str(out),
        "--operation.type", "delete_episodes", "--operation.episode_indices", "[1]",
    )  # fmt: skip
    return out


def merge_aggregate(parts: list[Path], out: Path) -> None:
    aggregate_datasets([_repo_id(p) for p in parts], _repo_id(out), roots=parts, aggr_root=out)


def merge_cli(parts: list[Path], out: Path) -> None:
    _edit(
        "--new_repo_id", _repo_id(out), "--new_root", str(out), "--operation.type", "merge",
        "--operation.repo_ids", str([_repo_id(p) for p in parts]), "--operation.roots", str([str(p) for p in parts]),
    )  # fmt: skip


PAIRS = [("tilde", "native"), ("native", "tilde"), ("tilde", "edited"), ("edited", "tilde")]
MERGES: dict[str, Callable[[list[Path], Path], None]] = {"aggregate": merge_aggregate, "cli": merge_cli}


def _load(root: Path) -> LeRobotDataset:
    return LeRobotDataset(_repo_id(root), root=root, video_backend=BACKEND)


def _frame(ds: LeRobotDataset, i: int) -> dict[str, Any]:
    item: dict[str, Any] = ds[i]
    return item


def check_merged(out: Path, parts: list[Path]) -> None:
    srcs = [_load(p) for p in parts]
    merged = _load(out)
    assert merged.meta.total_episodes == sum(s.meta.total_episodes for s in srcs)
    assert merged.meta.total_frames == sum(s.meta.total_frames for s in srcs) == len(merged)
    assert merged.meta.total_tasks == len({t for s in srcs for t in s.meta.tasks.index})

    for key, stats in merged.meta.stats.items():
        parts_stats = [s.meta.stats[key] for s in srcs]
        for name, value in stats.items():
            assert np.all(np.isfinite(value)), f"{key}/{name} is not finite"
        if merged.meta.features[key]["dtype"] == "video":
            assert stats["mean"].shape == (3, 1, 1)
            assert np.all((stats["min"] >= 0) & (stats["max"] <= 1))
        np.testing.assert_array_equal(stats["min"], np.min([p["min"] for p in parts_stats], axis=0))
        np.testing.assert_array_equal(stats["max"], np.max([p["max"] for p in parts_stats], axis=0))
        counts = np.array([p["count"][0] for p in parts_stats], dtype=np.float64)
        assert stats["count"][0] == counts.sum()
        weights = (counts / counts.sum()).reshape(-1, *([1] * stats["mean"].ndim))
        mean = (np.stack([p["mean"] for p in parts_stats]) * weights).sum(axis=0)
        np.testing.assert_allclose(stats["mean"], mean, rtol=1e-6, atol=1e-9)

    # Every episode's first and last frame, from the merged dataset and from its part.
    episode, frame = 0, 0
    for src in srcs:
        for ep in range(src.meta.total_episodes):
            ends = src.meta.episodes[ep]
            lo, hi = ends["dataset_from_index"], ends["dataset_to_index"]
            m_ep = merged.meta.episodes[episode]
            assert (m_ep["dataset_from_index"], m_ep["dataset_to_index"]) == (frame, frame + hi - lo)
            for k in (0, hi - lo - 1):
                a, b = _frame(src, lo + k), _frame(merged, frame + k)
                assert a["task"] == b["task"] and int(b["episode_index"]) == episode
                torch.testing.assert_close(a["observation.state"], b["observation.state"], rtol=0, atol=0)
                torch.testing.assert_close(a[CAM], b[CAM], rtol=0, atol=0)
            episode, frame = episode + 1, frame + hi - lo


def test_tilde_export_matches_what_lerobot_writes(tilde: Path, native: Path) -> None:
    t_meta = LeRobotDatasetMetadata(_repo_id(tilde), root=tilde)
    n_meta = LeRobotDatasetMetadata(_repo_id(native), root=native)
    assert features_equal_for_merge(t_meta.features, n_meta.features)
    assert t_meta.features[CAM]["info"].keys() == n_meta.features[CAM]["info"].keys()
    t_eps, n_eps = pq.read_schema(tilde / EPISODES_FILE), pq.read_schema(native / EPISODES_FILE)
    assert set(t_eps.names) == set(n_eps.names)
    for name in n_eps.names:
        assert t_eps.field(name).type == n_eps.field(name).type, name
    for key in n_meta.stats:
        for stat, value in n_meta.stats[key].items():
            assert np.shape(t_meta.stats[key][stat]) == np.shape(value), f"{key}/{stat}"
    ds = _load(tilde)
    assert len(ds) == t_meta.total_frames and _frame(ds, len(ds) - 1)[CAM].shape == (3, 48, 64)


@pytest.mark.parametrize("how", sorted(MERGES))
@pytest.mark.parametrize("pair", PAIRS, ids="+".join)
def test_merge(request: pytest.FixtureRequest, work: Path, how: str, pair: tuple[str, str]) -> None:
    parts = [Path(request.getfixturevalue(name)) for name in pair]
    out = work / f"merged_{how}_{'_'.join(pair)}"
    MERGES[how](parts, out)
    check_merged(out, parts)
