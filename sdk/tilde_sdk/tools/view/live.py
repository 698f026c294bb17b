"""The live view: open boards and cameras into a ViewLogger while a command runs.

    with LiveView(ViewLogger(rec, origin=time.monotonic())) as view:
        view.attach(hand); view.attach(tele); view.attach_camera(cam)
        ...                                   # teleop, record, a policy: the view follows
        view.action(targets_mm, host_time)    # what the host sent, when it sends

The subscriptions run on the boards' reader threads and the cameras' threads, so they only
append to a list; the view's own thread sends what came in every `period_s` (0.2 s, as Rerun's own
batcher) as columns, a chunk per entity: far cheaper than a log call per sample. The link
and the relay never wait for Rerun.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from types import TracebackType
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from ...link.subscriptions import Received
from ...protocol import Message
from ...protocol import messages as m
from ...recorder.sources import CameraLike, FrameLike
from ...twin.relay import Forwarded
from .logger import ViewLogger

log = logging.getLogger(__name__)


class Board(Protocol):
    """What the view needs of a board: a `Device` (DeltaHand, TeleHand) has it."""

    def subscribe(self, kind: type[Message], callback: Callable[[Received], None]) -> Callable[[], None]: ...


class LiveView:
    def __init__(self, logger: ViewLogger, *, period_s: float = 0.2) -> None:
        self.logger = logger
        self.period_s = period_s
        self._lock = threading.Lock()
        self._joint: list[tuple[float, m.JointState]] = []  # (host receive time, message)
        self._sliders: list[tuple[float, m.Sliders]] = []
        self._faults: list[m.Fault] = []
        self._actions: list[tuple[float, npt.NDArray[np.float64]]] = []
        self._frames: list[tuple[str, FrameLike]] = []
        self._unsubscribe: list[Callable[[], None]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="tilde-view", daemon=True)
        self.errors = 0  # batches Rerun refused (logged)

    # ---- sources -----------------------------------------------------------------------
    def attach(self, dev: Board) -> None:
        """A board: its JOINT_STATE and FAULT (DeltaHand) or SLIDERS (TeleHand) from now on."""
        for kind in (m.JointState, m.Sliders, m.Fault):
            self._unsubscribe.append(dev.subscribe(kind, self._on_message))

    def attach_camera(self, cam: CameraLike) -> None:
        name = cam.name
        self._unsubscribe.append(cam.subscribe(lambda frame: self._put(self._frames, (name, frame))))

    def action(self, target_mm: npt.ArrayLike, host_time: float | None = None) -> None:
        """Targets the host sent to the DeltaHand (12 values, mm), at `host_time` (default now)."""
        t = time.monotonic() if host_time is None else host_time
        self._put(self._actions, (t, np.asarray(target_mm, dtype=np.float64).reshape(-1)))

    def forwarded(self, f: Forwarded) -> None:
        """A relayed frame (the Relay's on_forward): the targets it sent are host actions."""
        self.action(np.asarray(f.targets_um, dtype=np.float64) / 1000.0, f.host_time)

    def _on_message(self, rec: Received) -> None:
        msg = rec.message
        if isinstance(msg, m.JointState):
            self._put(self._joint, (rec.host_time, msg))
        elif isinstance(msg, m.Sliders):
            self._put(self._sliders, (rec.host_time, msg))
        elif isinstance(msg, m.Fault):
            self._put(self._faults, msg)

    def _put(self, where: list[Any], item: Any) -> None:
        with self._lock:
            where.append(item)

    # ---- sending -------------------------------------------------------------------------
    def flush(self) -> None:
        """Sends everything that came in since the last flush."""
        with self._lock:
            joint, self._joint = self._joint, []
            sliders, self._sliders = self._sliders, []
            faults, self._faults = self._faults, []
            actions, self._actions = self._actions, []
            frames, self._frames = self._frames, []
        lg = self.logger
        for f in faults:
            lg.fault_seen(f)
        if joint:
            js = [s for _, s in joint]
            lg.joint_states(
                [t for t, _ in joint],
                [s.mcu_time_us for s in js],
                np.asarray([s.position_um for s in js]) / 1000.0,
                np.asarray([s.target_um for s in js]) / 1000.0,
                [s.fault_flags for s in js],
            )
        if sliders:
            sl = [s for _, s in sliders]
            lg.sliders([t for t, _ in sliders], [s.mcu_time_us for s in sl], np.asarray([s.joint_um for s in sl]) / 1e3)
        if actions:
            lg.actions([t for t, _ in actions], np.stack([a for _, a in actions]))
        for name, frame in frames:
            lg.image(name, frame.capture_time, frame.image)

    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            self._flush_logged()

    def _flush_logged(self) -> None:
        try:
            self.flush()
        except Exception:  # a bad batch must not end the view (nor the command it watches)
            self.errors += 1
            log.exception("tilde view: a batch was not sent")

    # ---- lifecycle -------------------------------------------------------------------------
    def start(self) -> LiveView:
        self._thread.start()
        return self

    def close(self) -> None:
        """Stops listening, sends what is left and flushes the recording."""
        for unsub in self._unsubscribe:
            unsub()
        self._unsubscribe.clear()
        self._stop.set()
        if self._thread.ident is not None:
            self._thread.join(timeout=5.0)
        self._flush_logged()
        self.logger.rec.flush()

    def __enter__(self) -> LiveView:
        return self.start()

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
