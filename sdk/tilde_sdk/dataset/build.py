"""Recorded episodes -> one synchronised zarr replay buffer (Diffusion Policy layout).

    data/state        (N, 12) float32  measured joint positions, mm
    data/action       (N, 12) float32  desired targets, mm: the host actions if the
                                       episode has any, else the TeleHand's joint
                                       values, else the DeltaHand's own target
    data/target       (N, 12) float32  the DeltaHand's target after limits and slew, mm
    data/effort       (N, 12) int16    motor command, permille
    data/mode         (N,)    uint8
    data/fault_flags  (N,)    uint16
    data/sliders      (N, 12) float32  TeleHand joint values, mm    (if recorded)
    data/sliders_raw  (N, 12) uint16   TeleHand ADC counts          (if recorded)
    data/img_<camera> (N, H, W, 3) uint8 RGB                        (per camera)
    data/timestamp    (N,)    float64  the tick, host monotonic s
    meta/episode_ends (E,)    int64    cumulative: episode i is [ends[i-1], ends[i])

Ticks follow sync.py. Written as zarr format 2 (DP's ReplayBuffer reads it with
zarr 2), into `<out>.partial` and renamed when done. Per-episode meta and the
build settings go into the root attrs under "tilde".
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import zarr
from zarr.core.common import JSON

from ..desired_source import DesiredSource
from ..recorder.desired import resolve_source
from ..recorder.episode_format import ACTIONS, JOINT_STATE, SLIDERS
from ..recorder.reader import Episode, FrameStore, list_episodes, load_episode
from .images import resize_frame
from .sync import hold_indices, tick_times

ActionSource = DesiredSource
FORMAT = "tilde-replay-buffer"
FORMAT_VERSION = 1
SYNC_RULE = (
    "ticks at rate_hz from the latest first sample of the streams used to the earliest last sample; "
    "each stream gives its latest sample at or before the tick (sample-and-hold)"
)
_BLOSC: dict[str, JSON] = {"id": "blosc", "cname": "lz4", "clevel": 5, "shuffle": 1}  # fast to decode while training
_IMAGE_BATCH = 64  # frames decoded and appended at a time: bounded memory on long episodes


@dataclass(frozen=True)
class BuildConfig:
    rate_hz: float = 20.0
    include_incomplete: bool = False
    image_size: tuple[int, int] | None = None  # (height, width) to resize to; None keeps the camera's
    cameras: Sequence[str] | None = None  # None: every camera of the first episode used
    action_source: ActionSource = "auto"
    overwrite: bool = False
    tags: Sequence[str] | None = None  # build only episodes tagged with every one of these (meta.json "tags")


@dataclass
class BuildReport:
    path: Path
    episodes: list[dict[str, Any]] = field(default_factory=list)
    skipped: list[dict[str, str]] = field(default_factory=list)

    @property
    def steps(self) -> int:
        return sum(int(e["length"]) for e in self.episodes)


class _Skip(Exception):
    pass


def _um_to_mm(values: npt.NDArray[Any]) -> npt.NDArray[np.float32]:
    return (values.astype(np.float64) / 1000.0).astype(np.float32)


class _Builder:
    def __init__(self, group: zarr.Group, config: BuildConfig) -> None:
        self.group = group
        self.data = group.require_group("data")
        self.meta = group.require_group("meta")
        self.config = config
        self.cameras: list[str] | None = None if config.cameras is None else list(config.cameras)
        self.has_sliders: bool | None = None
        self.ends: list[int] = []

    def _array(self, key: str, row_shape: tuple[int, ...], dtype: str, chunk_rows: int = 1024) -> zarr.Array[Any]:
        if key in self.data:
            arr = self.data[key]
            assert isinstance(arr, zarr.Array)
            if arr.shape[1:] != row_shape:
                raise ValueError(f"data/{key}: rows of shape {row_shape}, earlier episodes have {arr.shape[1:]}")
            return arr
        image = key.startswith("img_")
        return self.data.create_array(
            key,
            shape=(0, *row_shape),
            dtype=dtype,
            chunks=(1 if image else chunk_rows, *row_shape),
            compressors=_BLOSC,
        )

    def add(self, ep: Episode) -> dict[str, Any]:
        cfg = self.config
        js = ep.stream(JOINT_STATE)
        if len(js) == 0:
            raise _Skip("no JOINT_STATE samples")
        # The first episode used decides the cameras and whether SLIDERS are in the dataset.
        cams = sorted(ep.cameras) if self.cameras is None else self.cameras
        missing = [c for c in cams if c not in ep.cameras or len(ep.cameras[c]) == 0]
        if missing:
            raise _Skip(f"no frames from camera(s) {missing}")
        for cam in cams:
            shape = (*cfg.image_size, 3) if cfg.image_size else ep.cameras[cam].shape
            arr = self.data.get("img_" + cam)
            if isinstance(arr, zarr.Array) and arr.shape[1:] != shape:
                raise ValueError(
                    f"{ep.path}: camera {cam} gives {shape} images, earlier episodes {arr.shape[1:]}; set image_size"
                )
        sl = ep.stream(SLIDERS)
        has_sliders = len(sl) > 0 if self.has_sliders is None else self.has_sliders
        if has_sliders and len(sl) == 0:
            raise _Skip("no SLIDERS samples (earlier episodes have them)")
        acts = ep.stream(ACTIONS)
        source = resolve_source(ep, cfg.action_source)  # the one rule replay and plots use too
        if source == "actions" and len(acts) == 0:
            raise _Skip("no host actions")
        if source == "sliders" and len(sl) == 0:
            raise _Skip("no SLIDERS samples for the actions")

        times: dict[str, npt.NDArray[np.float64]] = {"joint_state": js["host_time"]}
        if has_sliders:
            times["sliders"] = sl["host_time"]
        if source == "actions":
            times["actions"] = acts["host_time"]
        for cam in cams:
            times["cam_" + cam] = ep.cameras[cam].capture_time
        ticks = tick_times(
            [float(t.min()) for t in times.values()], [float(t.max()) for t in times.values()], cfg.rate_hz
        )
        if len(ticks) == 0:
            raise _Skip("the streams never overlap")
        idx = {name: hold_indices(t, ticks) for name, t in times.items()}

        j = js[idx["joint_state"]]
        columns: dict[str, npt.NDArray[Any]] = {
            "state": _um_to_mm(j["position_um"]),
            "target": _um_to_mm(j["target_um"]),
            "effort": j["effort"].astype(np.int16),
            "mode": j["mode"].astype(np.uint8),
            "fault_flags": j["fault_flags"].astype(np.uint16),
            "timestamp": ticks,
        }
        if has_sliders:
            s = sl[idx["sliders"]]
            columns["sliders"] = _um_to_mm(s["joint_um"])
            columns["sliders_raw"] = s["raw"].astype(np.uint16)
        if source == "actions":
            columns["action"] = (acts[idx["actions"]]["target_um"].astype(np.float64) / 1000.0).astype(np.float32)
        else:
            columns["action"] = columns["sliders"] if source == "sliders" else columns["target"]
        for key, values in columns.items():
            self._array(key, values.shape[1:], values.dtype.str).append(values)
        for cam in cams:
            self._add_images(cam, ep.cameras[cam], idx["cam_" + cam])
        self.ends.append((self.ends[-1] if self.ends else 0) + len(ticks))
        self.cameras, self.has_sliders = cams, has_sliders
        m = ep.meta
        return {
            "source": str(ep.path),
            "episode_index": m.get("episode_index"),
            "task": m.get("task", ""),
            "tags": list(episode_tags(m)),
            "complete": ep.complete,
            "end_reason": m.get("end_reason"),
            "action_source": source,
            "length": len(ticks),
            "t0": float(ticks[0]),
            "start_wall_time": m.get("start_wall_time"),
            "rate_ok": m.get("rate_ok"),
            "boards": {r: {k: b.get(k) for k in ("firmware", "schema_hash")} for r, b in m.get("boards", {}).items()},
            "torn_bytes": {k: t.bytes for k, t in ep.torn.items() if t.bytes},
        }

    def _add_images(self, cam: str, store: FrameStore, frames: npt.NDArray[np.int64]) -> None:
        size = self.config.image_size
        cache: tuple[int, npt.NDArray[np.uint8]] | None = None
        batch: list[npt.NDArray[np.uint8]] = []
        arr: zarr.Array[Any] | None = None
        for i in frames:
            if cache is None or cache[0] != i:  # sample-and-hold repeats a frame: decode it once
                img = store.image(int(i))
                img = resize_frame(img, size)
                cache = (int(i), img)
            batch.append(cache[1])
            if len(batch) == _IMAGE_BATCH:
                arr = arr or self._array("img_" + cam, batch[0].shape, "|u1")
                arr.append(np.stack(batch))
                batch.clear()
        if batch:
            arr = arr or self._array("img_" + cam, batch[0].shape, "|u1")
            arr.append(np.stack(batch))

    def finish(self, episodes: list[dict[str, Any]], skipped: list[dict[str, str]]) -> None:
        ends = self.meta.create_array(
            "episode_ends", shape=(len(self.ends),), dtype="<i8", chunks=(max(1, len(self.ends)),)
        )
        if self.ends:
            ends[:] = np.asarray(self.ends, dtype=np.int64)
        self.group.attrs["tilde"] = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "rate_hz": self.config.rate_hz,
            "sync_rule": SYNC_RULE,
            "config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self.config).items()},
            "cameras": self.cameras or [],
            "units": {"state": "mm", "action": "mm", "target": "mm", "sliders": "mm", "effort": "permille"},
            "episodes": episodes,
            "skipped": skipped,
            "built_wall_time": time.time(),
        }


def episode_tags(meta: dict[str, Any]) -> tuple[str, ...]:
    """An episode's tags (EpisodeSettings.tags); () for episodes recorded before tags existed."""
    tags = meta.get("tags") or ()
    return tuple(str(t) for t in tags)


def build_replay_buffer(recordings: Path | Sequence[Path], out: Path, config: BuildConfig | None = None) -> BuildReport:
    """Builds `out` (a .zarr folder) from one or more recording folders."""
    cfg = config or BuildConfig()
    roots = [Path(recordings)] if isinstance(recordings, (str, Path)) else [Path(r) for r in recordings]
    out = Path(out)
    if out.exists() and not cfg.overwrite:
        raise FileExistsError(f"{out} exists; set overwrite to replace it")
    partial = out.with_name(out.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)
    builder = _Builder(zarr.open_group(str(partial), mode="w", zarr_format=2), cfg)
    report = BuildReport(out)
    # A lone string is one tag, not its letters.
    wanted_tags = (cfg.tags,) if isinstance(cfg.tags, str) else tuple(cfg.tags or ())
    for root in roots:
        for path in list_episodes(root):
            try:
                ep = load_episode(path)
            except FileNotFoundError as exc:  # killed before its meta.json was written
                report.skipped.append({"source": str(path), "reason": str(exc)})
                continue
            with ep:
                if not ep.complete and not cfg.include_incomplete:
                    report.skipped.append({"source": str(path), "reason": "incomplete"})
                    continue
                missing = [t for t in wanted_tags if t not in episode_tags(ep.meta)]
                if missing:
                    report.skipped.append({"source": str(path), "reason": f"not tagged {missing}"})
                    continue
                try:
                    report.episodes.append(builder.add(ep))
                except _Skip as why:
                    report.skipped.append({"source": str(path), "reason": str(why)})
    if not report.episodes:
        shutil.rmtree(partial, ignore_errors=True)
        raise ValueError(f"no episode to build from {[str(r) for r in roots]}: {report.skipped}")
    builder.finish(report.episodes, report.skipped)
    if out.exists():
        shutil.rmtree(out)
    partial.rename(out)
    return report


def write_replay_buffer(
    out: Path,
    episodes: Sequence[dict[str, npt.NDArray[Any]]],
    rate_hz: float,
    episode_meta: Sequence[dict[str, Any]] | None = None,
    overwrite: bool = False,
) -> BuildReport:
    """Episodes already on the tick grid (each a dict of equal-length columns: "state", "action",
    "img_<camera>", ...) -> the same replay buffer `build_replay_buffer` writes. For data that is
    not a recording, e.g. a simulator driven without boards."""
    out = Path(out)
    if out.exists() and not overwrite:
        raise FileExistsError(f"{out} exists (overwrite=False)")
    if not episodes:
        raise ValueError("no episodes to write")
    metas = list(episode_meta) if episode_meta is not None else [{} for _ in episodes]
    if len(metas) != len(episodes):
        raise ValueError(f"{len(metas)} episode_meta entries for {len(episodes)} episodes")
    partial = out.with_name(out.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)
    builder = _Builder(zarr.open_group(str(partial), mode="w", zarr_format=2), BuildConfig(rate_hz=rate_hz))
    keys = sorted(episodes[0])
    report = BuildReport(out)
    for i, ep in enumerate(episodes):
        if sorted(ep) != keys:
            raise ValueError(f"episode {i} has columns {sorted(ep)}, episode 0 {keys}")
        lengths = {k: len(v) for k, v in ep.items()}
        if len(set(lengths.values())) != 1 or 0 in lengths.values():
            raise ValueError(f"episode {i}: columns of unequal or zero length {lengths}")
        for key in keys:
            values = np.asarray(ep[key])
            builder._array(key, values.shape[1:], values.dtype.str).append(values)
        builder.ends.append((builder.ends[-1] if builder.ends else 0) + next(iter(lengths.values())))
        report.episodes.append({"length": next(iter(lengths.values())), **metas[i]})
    builder.cameras = [k[len("img_") :] for k in keys if k.startswith("img_")]
    builder.finish(report.episodes, [])
    shutil.rmtree(out, ignore_errors=True)
    partial.rename(out)
    return report
