"""One episode: subscribe to the sources, write their samples, finish the meta.

The callbacks run on the device reader threads and camera threads; they pack a row
(or take a frame) and enqueue it, nothing more. meta.json is written when the
episode starts, with complete=false, and rewritten atomically by `stop()`; so a
crashed or cut-off episode says complete=false by itself.
"""

from __future__ import annotations

import datetime
import math
import shutil
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from ..link.device import Device
from ..link.subscriptions import Received
from ..protocol import messages as m
from .episode_format import (
    ACTIONS,
    DISCARDED_DIR,
    FORMAT_VERSION,
    JOINT_STATE,
    META_FILE,
    N_JOINTS,
    SLIDERS,
    StreamSpec,
    camera_stream,
)
from .metadata import board_meta, clock_meta, link_meta
from .rates import RateReport, check_rates
from .records import read_json, write_json_atomic
from .sources import CameraLike, FrameLike
from .writer import EpisodeWriter, WriterConfig


@dataclass(frozen=True)
class EpisodeSources:
    """What an episode records from. Any may be absent; the recorder owns none of them."""

    deltahand: Device | None = None  # JOINT_STATE
    telehand: Device | None = None  # SLIDERS
    cameras: Sequence[CameraLike] = ()

    def devices(self) -> dict[str, Device]:
        return {r: d for r, d in (("deltahand", self.deltahand), ("telehand", self.telehand)) if d is not None}


@dataclass(frozen=True)
class EpisodeSettings:
    task: str
    rig: Mapping[str, Any] = field(default_factory=dict)
    calibration: Mapping[str, Any] = field(default_factory=dict)
    target_rates: Mapping[str, float | None] = field(default_factory=dict)  # by stream name
    min_rate_fraction: float | None = 0.84
    writer: WriterConfig = field(default_factory=WriterConfig)
    # Labels for what kind of data this is (e.g. "dagger" for a correction), so a dataset
    # can be built from, or told apart by, them; written to meta.json as a list.
    tags: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        tags: Any = self.tags  # checked at run time: a lone str would pass as its letters
        if isinstance(tags, str) or not all(isinstance(t, str) and t for t in tags):
            raise ValueError(f"tags must be a sequence of non-empty strings, got {tags!r}")
        object.__setattr__(self, "tags", tuple(tags))


def _mapped(device: Device, mcu_us: int) -> float:
    clock = device.clock
    return clock.to_host(mcu_us) if clock.valid else math.nan


class EpisodeRecorder:
    def __init__(self, folder: Path, index: int, sources: EpisodeSources, settings: EpisodeSettings) -> None:
        self.folder = folder
        self.index = index
        self.sources = sources
        self.settings = settings
        self.writer = EpisodeWriter(folder, settings.writer)
        self.times: dict[str, list[float]] = {}
        self.frame_indices: dict[str, list[int]] = {}
        self.meta: dict[str, Any] = {}
        self.start_time = math.nan
        self.stop_time = math.nan
        self.rates: RateReport | None = None
        self._unsubscribe: list[Callable[[], None]] = []
        self._lock = threading.Lock()
        self._recording = False

    # ---- lifecycle -----------------------------------------------------------
    def start(self) -> None:
        self.folder.mkdir(parents=True, exist_ok=False)
        specs: list[StreamSpec] = [ACTIONS]
        if self.sources.deltahand is not None:
            specs.append(JOINT_STATE)
        if self.sources.telehand is not None:
            specs.append(SLIDERS)
        for spec in specs:
            self.writer.add_stream(spec)
            self.times[spec.name] = []
        cams = {}
        for cam in self.sources.cameras:
            stream = self.writer.add_camera(cam.name)
            self.times[stream] = []
            self.frame_indices[stream] = []
            cams[cam.name] = {"stream": stream, "file": stream + ".rec", "target_fps": cam.target_fps}
        if len(cams) != len(self.sources.cameras):
            raise ValueError("camera names must be unique")
        wall = time.time()
        devices = self.sources.devices()
        self.meta = {
            "format": "tilde-episode",
            "format_version": FORMAT_VERSION,
            "episode_index": self.index,
            "task": self.settings.task,
            "tags": list(self.settings.tags),
            "complete": False,
            "end_reason": None,
            "start_wall_time": wall,
            "start_wall_iso": datetime.datetime.fromtimestamp(wall, datetime.UTC).isoformat(),
            "start_host_time": time.monotonic(),  # rewritten when the sources are subscribed
            "rig": dict(self.settings.rig),
            "calibration": dict(self.settings.calibration),
            "boards": {role: board_meta(d) | {"clock_at_start": clock_meta(d.clock)} for role, d in devices.items()},
            "link_at_start": {role: link_meta(d) for role, d in devices.items()},
            "cameras": cams,
            "streams": {s.name: {"file": s.file, "fields": [list(f) for f in s.fields]} for s in specs},
            "target_rates": {name: self.settings.target_rates.get(name) for name in self.times},
            "writer": {
                "flush_interval_s": self.settings.writer.flush_interval_s,
                "fsync": self.settings.writer.fsync,
                "jpeg_quality": self.settings.writer.jpeg_quality,
            },
        }
        write_json_atomic(self.folder / META_FILE, self.meta, fsync=self.settings.writer.fsync)
        self.writer.start()
        self._recording = True
        self.start_time = self.meta["start_host_time"] = time.monotonic()
        if self.sources.deltahand is not None:
            self._unsubscribe.append(self.sources.deltahand.subscribe(m.JointState, self._on_joint_state))
        if self.sources.telehand is not None:
            self._unsubscribe.append(self.sources.telehand.subscribe(m.Sliders, self._on_sliders))
        for cam in self.sources.cameras:
            self._unsubscribe.append(cam.subscribe(self._frame_callback(camera_stream(cam.name))))

    def stop(self, *, complete: bool, end_reason: str) -> dict[str, Any]:
        """Unsubscribes, writes what is queued, checks rates, rewrites meta.json."""
        with self._lock:
            if not self._recording:
                return self.meta
            self._recording = False
        for unsub in self._unsubscribe:
            unsub()
        self._unsubscribe.clear()
        self.stop_time = time.monotonic()
        self.writer.close()
        self.rates = check_rates(
            {k: np.asarray(v) for k, v in self.times.items()},
            dict(self.meta["target_rates"]),
            self.start_time,
            self.stop_time,
            min_fraction=self.settings.min_rate_fraction,
            dropped=self.writer.dropped,
            indices={k: np.asarray(v) for k, v in self.frame_indices.items()},
        )
        devices = self.sources.devices()
        error = self.writer.error
        self.meta.update(
            complete=complete and error is None,
            end_reason=end_reason if error is None else f"writer error: {error}",
            stop_host_time=self.stop_time,
            duration_s=self.stop_time - self.start_time,
            samples=self.writer.records(),
            dropped=dict(self.writer.dropped),
            rates=self.rates.to_json(),
            rate_ok=self.rates.ok,
            link_at_stop={role: link_meta(d) for role, d in devices.items()},
            clock_at_stop={role: clock_meta(d.clock) for role, d in devices.items()},
        )
        write_json_atomic(self.folder / META_FILE, self.meta, fsync=True)
        return self.meta

    @property
    def recording(self) -> bool:
        return self._recording

    def elapsed(self) -> float:
        return time.monotonic() - self.start_time

    def samples(self) -> dict[str, int]:
        return {k: len(v) for k, v in self.times.items()}

    # ---- producers -----------------------------------------------------------
    def log_action(self, targets_um: Sequence[float] | npt.NDArray[Any], host_time: float | None = None) -> bool:
        """Records one host-sent target vector (12 joints, um). False if dropped or not recording."""
        if not self._recording:
            return False
        t = time.monotonic() if host_time is None else float(host_time)
        values = [float(v) for v in targets_um]
        if len(values) != N_JOINTS:
            raise ValueError(f"targets_um needs {N_JOINTS} values, got {len(values)}")
        if self.writer.put_row(ACTIONS.name, ACTIONS.struct.pack(t, *values)):
            self.times[ACTIONS.name].append(t)
            return True
        return False

    def _on_joint_state(self, rec: Received) -> None:
        msg = rec.message
        assert isinstance(msg, m.JointState)
        dev = self.sources.deltahand
        assert dev is not None
        row = JOINT_STATE.struct.pack(
            rec.host_time,
            msg.mcu_time_us,
            _mapped(dev, msg.mcu_time_us),
            rec.seq,
            *msg.position_um,
            *msg.target_um,
            *msg.effort,
            msg.mode,
            msg.fault_flags,
        )
        if self.writer.put_row(JOINT_STATE.name, row):
            self.times[JOINT_STATE.name].append(rec.host_time)

    def _on_sliders(self, rec: Received) -> None:
        msg = rec.message
        assert isinstance(msg, m.Sliders)
        dev = self.sources.telehand
        assert dev is not None
        row = SLIDERS.struct.pack(
            rec.host_time, msg.mcu_time_us, _mapped(dev, msg.mcu_time_us), rec.seq, *msg.raw, *msg.joint_um, msg.status
        )
        if self.writer.put_row(SLIDERS.name, row):
            self.times[SLIDERS.name].append(rec.host_time)

    def _frame_callback(self, stream: str) -> Callable[[FrameLike], None]:
        def on_frame(frame: FrameLike) -> None:
            if self._recording and self.writer.put_frame(stream, frame, time.monotonic()):
                self.times[stream].append(frame.capture_time)
                self.frame_indices[stream].append(frame.index)

        return on_frame


def discard_episode(folder: Path, reason: str) -> Path:
    """Moves an episode to <root>/discarded/<name>-<n>/ and notes why in its meta."""
    target_dir = folder.parent / DISCARDED_DIR
    target_dir.mkdir(exist_ok=True)
    n = 0
    while (target := target_dir / f"{folder.name}-{n}").exists():
        n += 1
    shutil.move(str(folder), target)
    meta_path = target / META_FILE
    meta: dict[str, Any] = read_json(meta_path) if meta_path.exists() else {}
    meta["discarded"] = reason
    write_json_atomic(meta_path, meta)
    return target
