"""Episode management, as LeRobot and ALOHA do it: record, reset, repeat.

The session records up to `num_episodes` episodes into one folder. Each episode
runs until its time limit or a key; a reset phase follows (teleop stays on: the
session never owns teleop, it only stops writing). Keys:

| key      | while recording                         | during the reset             |
|----------|-----------------------------------------|------------------------------|
| NEXT     | save the episode                        | end the reset early          |
| RERECORD | throw the episode away, record it again | throw the last saved one away|
| DISCARD  | throw the episode away                  | throw the last saved one away|
| STOP     | save the episode, end the session       | end the session              |

Thrown-away episodes move to `discarded/` and their index is used again, so the
saved ones stay numbered 0, 1, 2... A session resumes into an existing folder
(numbering continues) only if task, boards' schema and cameras match. A board
that disconnects ends the session; its episode keeps what was written and stays
complete=false. Progress goes to `on_status` (on the session's thread).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy.typing as npt

from ..errors import DisconnectedError, TildeError
from ..link.device import Device
from .episode import EpisodeRecorder, EpisodeSettings, EpisodeSources, discard_episode
from .episode_format import (
    ACTIONS,
    DATASET_FILE,
    JOINT_STATE,
    SLIDERS,
    camera_stream,
    check_name,
    episode_index,
    episode_name,
)
from .episode_format import list_episode_dirs as _episode_dirs
from .keys import EpisodeKey, KeySource
from .metadata import board_meta, manifest, resume_mismatches
from .records import read_json, write_json_atomic
from .sources import CameraLike
from .writer import WriterConfig

Phase = Literal["recording", "reset", "done"]
Event = Literal["tick", "started", "saved", "discarded", "warning", "reset", "disconnected", "stopped", "error"]


class ResumeMismatchError(TildeError, ValueError):
    """The folder holds a recording this session cannot continue."""


class DisconnectWatch:
    """Which of a session's boards went away, told by their disconnect hooks (on the reader
    threads) or seen as not connected; `attach()` returns the unhook callables."""

    def __init__(self, devices: Mapping[str, Device]) -> None:
        self.devices = dict(devices)
        self.gone: list[str] = []

    def attach(self) -> list[Callable[[], None]]:
        return [d.on_disconnect(self._hook(role)) for role, d in self.devices.items()]

    def _hook(self, role: str) -> Callable[[DisconnectedError], None]:
        def hook(err: DisconnectedError) -> None:
            self.gone.append(f"{role}: {err}")

        return hook

    def reason(self) -> str | None:
        """Why a board is gone, if one is (even if it came back since: its stream has a hole)."""
        if self.gone:
            return self.gone[0]
        for role, dev in self.devices.items():
            if not dev.connected:
                return f"{role} on {dev.port_name} is gone"
        return None


def open_root(root: Path, wanted: Mapping[str, Any], *, resume: bool, what: str = "resume into") -> int:
    """Makes `root` a recording folder described by `wanted` (its dataset.json), or checks that
    the one there matches when `resume`; returns the next episode index."""
    path = root / DATASET_FILE
    if path.exists():
        if not resume:
            raise FileExistsError(
                f"{root} already holds a recording ({len(_episode_dirs(root))} episodes); resume to continue it"
            )
        problems = resume_mismatches(read_json(path), wanted)
        if problems:
            raise ResumeMismatchError(f"cannot {what} {root}: " + "; ".join(problems))
    else:
        if root.exists() and any(root.iterdir()):
            raise FileExistsError(f"{root} is not empty and holds no {DATASET_FILE}")
        root.mkdir(parents=True, exist_ok=True)
        write_json_atomic(path, dict(wanted) | {"created_wall_time": time.time()})
    dirs = _episode_dirs(root)
    last = episode_index(dirs[-1]) if dirs else None
    return 0 if last is None else last + 1


@dataclass(frozen=True)
class SessionConfig:
    root: Path
    task: str
    num_episodes: int = 50
    episode_time_s: float = 60.0
    reset_time_s: float = 10.0
    resume: bool = False
    rig: Mapping[str, Any] = field(default_factory=dict)
    calibration: Mapping[str, Any] = field(default_factory=dict)
    target_rates: Mapping[str, float] = field(default_factory=dict)  # overrides by stream name
    min_rate_fraction: float | None = 0.84  # ALOHA: 42 of 50 Hz
    discard_low_rate: bool = False  # else warn only
    writer: WriterConfig = field(default_factory=WriterConfig)
    status_interval_s: float = 0.25
    poll_interval_s: float = 0.01

    def __post_init__(self) -> None:
        if self.num_episodes < 1 or self.episode_time_s <= 0 or self.reset_time_s < 0:
            raise ValueError("need num_episodes >= 1, episode_time_s > 0 and reset_time_s >= 0")
        if not self.task:
            raise ValueError("a task description is required")


@dataclass(frozen=True)
class SessionStatus:
    event: Event
    phase: Phase
    episode_index: int
    saved: int
    num_episodes: int
    elapsed_s: float
    limit_s: float
    samples: dict[str, int] = field(default_factory=dict)
    dropped: dict[str, int] = field(default_factory=dict)
    message: str = ""


@dataclass
class SessionResult:
    saved: list[Path] = field(default_factory=list)
    discarded: list[Path] = field(default_factory=list)
    incomplete: list[Path] = field(default_factory=list)  # cut off by a disconnect or an error
    stopped_by: Literal["done", "stop", "disconnected", "error", "interrupted"] = "done"
    error: str | None = None

    @property
    def disconnected(self) -> bool:
        return self.stopped_by == "disconnected"


_Outcome = Literal["saved", "stop", "discarded", "disconnected", "error"]


class RecordingSession:
    def __init__(
        self,
        config: SessionConfig,
        *,
        deltahand: Device | None = None,
        telehand: Device | None = None,
        cameras: Sequence[CameraLike] = (),
        keys: KeySource | None = None,
        on_status: Callable[[SessionStatus], None] | None = None,
    ) -> None:
        if deltahand is None and telehand is None and not cameras:
            raise ValueError("nothing to record: give a DeltaHand, a TeleHand or a camera")
        names = [check_name(c.name) for c in cameras]
        if len(set(names)) != len(names):
            raise ValueError(f"camera names must be unique, got {names}")
        self.config = config
        self.sources = EpisodeSources(deltahand, telehand, tuple(cameras))
        self.keys = keys
        self.on_status = on_status
        self.result = SessionResult()
        self.next_index = 0
        self._current: EpisodeRecorder | None = None
        self._session_saved: list[Path] = []
        self._last_status = 0.0
        self._watch = DisconnectWatch(self.sources.devices())
        self._episode_settings: EpisodeSettings | None = None

    # ---- public --------------------------------------------------------------
    def log_action(self, targets_um: Sequence[float] | npt.NDArray[Any], host_time: float | None = None) -> bool:
        """For the twin relay, policy runner or replay: one host-sent target vector
        (12 values, um). Kept only while an episode records; False otherwise."""
        rec = self._current
        return rec.log_action(targets_um, host_time) if rec is not None else False

    @property
    def saved_count(self) -> int:
        """Episodes saved by this session (a resumed folder's earlier ones not counted)."""
        return len(self._session_saved)

    def run(self) -> SessionResult:
        self._prepare()
        hooks = self._watch.attach()
        try:
            while self.saved_count < self.config.num_episodes:
                outcome = self._record_one()
                if outcome in ("stop", "disconnected", "error"):
                    self.result.stopped_by = "stop" if outcome == "stop" else outcome
                    break
                if self.saved_count >= self.config.num_episodes:
                    break
                if not self._reset_phase():
                    break
        except BaseException as exc:
            rec = self._current
            if rec is not None:  # Ctrl-C or a failing status renderer: keep the data, complete=false
                rec.stop(complete=False, end_reason=f"interrupted: {type(exc).__name__}")
                self.result.incomplete.append(rec.folder)
                self._current = None
            self.result.stopped_by = "interrupted"
            raise
        finally:
            for unhook in hooks:
                unhook()
        self._emit("stopped", "done", 0.0, 0.0, message=f"{self.saved_count} episode(s) in {self.config.root}")
        return self.result

    # ---- set-up --------------------------------------------------------------
    def _prepare(self) -> None:
        cfg = self.config
        boards = {role: board_meta(d) for role, d in self.sources.devices().items()}
        wanted = manifest(cfg.task, boards, [c.name for c in self.sources.cameras])
        self.next_index = open_root(cfg.root, wanted, resume=cfg.resume)
        self._episode_settings = self._settings()  # asks the boards their rates once, not per episode

    def _settings(self) -> EpisodeSettings:
        cfg = self.config
        rates: dict[str, float | None] = {ACTIONS.name: None}
        if self.sources.deltahand is not None:
            rates[JOINT_STATE.name] = _param_rate(self.sources.deltahand, "STATE_HZ")
        if self.sources.telehand is not None:
            tele = self.sources.telehand
            # With twin forwarding on, the TeleHand streams at its lower SLIDERS_TWIN_HZ.
            twin = _param_rate(tele, "TWIN_ENABLE")
            rates[SLIDERS.name] = _param_rate(tele, "SLIDERS_TWIN_HZ" if twin else "SLIDERS_HZ")
        for cam in self.sources.cameras:
            rates[camera_stream(cam.name)] = cam.target_fps
        rates.update(cfg.target_rates)
        return EpisodeSettings(cfg.task, cfg.rig, cfg.calibration, rates, cfg.min_rate_fraction, cfg.writer)

    # ---- phases --------------------------------------------------------------
    def _record_one(self) -> _Outcome:
        cfg = self.config
        index = self.next_index
        assert self._episode_settings is not None
        rec = EpisodeRecorder(cfg.root / episode_name(index), index, self.sources, self._episode_settings)
        rec.start()
        self._current = rec
        limit = cfg.episode_time_s
        self._emit("started", "recording", 0.0, limit, rec, f"recording episode {index}")
        key: EpisodeKey | None = None
        reason = "time limit"
        gone: str | None = None
        while rec.elapsed() < limit:
            gone = self._watch.reason()
            if gone or rec.writer.error is not None:
                break
            key = self.keys.poll() if self.keys is not None else None
            if key is not None:
                reason = f"key {key.value}"
                break
            self._tick("recording", rec.elapsed(), limit, rec)
            time.sleep(cfg.poll_interval_s)
        self._current = None
        if gone or rec.writer.error is not None:
            why = f"disconnected: {gone}" if gone else f"writer error: {rec.writer.error}"
            meta = rec.stop(complete=False, end_reason=why)
            self.result.incomplete.append(rec.folder)
            event: Event = "disconnected" if gone else "error"
            self.result.error = why
            self._emit(event, "done", meta["duration_s"], limit, rec, f"episode {index} kept as incomplete; {why}")
            return "disconnected" if gone else "error"
        if key in (EpisodeKey.RERECORD, EpisodeKey.DISCARD):
            rec.stop(complete=False, end_reason=reason)
            self._discard(rec.folder, "re-record" if key is EpisodeKey.RERECORD else "discard key")
            return "discarded"
        meta = rec.stop(complete=True, end_reason=reason)
        assert rec.rates is not None
        for warning in rec.rates.warnings:
            self._emit("warning", "recording", meta["duration_s"], limit, rec, warning)
        if cfg.discard_low_rate and not rec.rates.ok:
            self._discard(rec.folder, "rate below minimum")
            return "stop" if key is EpisodeKey.STOP else "discarded"
        self._session_saved.append(rec.folder)
        self.result.saved.append(rec.folder)
        self.next_index = index + 1
        self._emit("saved", "recording", meta["duration_s"], limit, rec, f"saved episode {index} ({reason})")
        return "stop" if key is EpisodeKey.STOP else "saved"

    def _reset_phase(self) -> bool:
        """False if the session should end."""
        cfg = self.config
        start = time.monotonic()
        self._emit("reset", "reset", 0.0, cfg.reset_time_s, message="reset the scene")
        while (elapsed := time.monotonic() - start) < cfg.reset_time_s:
            gone = self._watch.reason()
            if gone:
                self.result.stopped_by = "disconnected"
                self.result.error = f"disconnected: {gone}"
                self._emit("disconnected", "done", elapsed, cfg.reset_time_s, message=self.result.error)
                return False
            key = self.keys.poll() if self.keys is not None else None
            if key is EpisodeKey.NEXT:
                return True
            if key is EpisodeKey.STOP:
                self.result.stopped_by = "stop"
                return False
            if key in (EpisodeKey.RERECORD, EpisodeKey.DISCARD) and self._session_saved:
                last = self._session_saved.pop()
                self.result.saved.remove(last)
                self._discard(last, "thrown away during the reset")
                index = episode_index(last)
                assert index is not None
                self.next_index = index
            self._tick("reset", elapsed, cfg.reset_time_s, None)
            time.sleep(cfg.poll_interval_s)
        return True

    # ---- helpers -------------------------------------------------------------
    def _discard(self, folder: Path, reason: str) -> None:
        moved = discard_episode(folder, reason)
        self.result.discarded.append(moved)
        self._emit("discarded", "reset", 0.0, 0.0, message=f"{folder.name} thrown away ({reason}): {moved}")

    def _tick(self, phase: Phase, elapsed: float, limit: float, rec: EpisodeRecorder | None) -> None:
        now = time.monotonic()
        if now - self._last_status >= self.config.status_interval_s:
            self._last_status = now
            self._emit("tick", phase, elapsed, limit, rec)

    def _emit(
        self,
        event: Event,
        phase: Phase,
        elapsed: float,
        limit: float,
        rec: EpisodeRecorder | None = None,
        message: str = "",
    ) -> None:
        if self.on_status is None:
            return
        self.on_status(
            SessionStatus(
                event=event,
                phase=phase,
                episode_index=rec.index if rec is not None else self.next_index,
                saved=self.saved_count,
                num_episodes=self.config.num_episodes,
                elapsed_s=elapsed,
                limit_s=limit,
                samples=rec.samples() if rec is not None else {},
                dropped=dict(rec.writer.dropped) if rec is not None else {},
                message=message,
            )
        )


def _param_rate(device: Device, param: str) -> float | None:
    """The board's configured stream rate, or None if it will not say."""
    try:
        return float(device.get_param(param))
    except (TildeError, ValueError):
        return None
