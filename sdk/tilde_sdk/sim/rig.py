"""The virtual rig: the simavr TeleHand and the virtual DeltaHand, wired for twin mode,
with a scripted operator that moves the TeleHand's sliders.

    with VirtualRig() as rig, TeleHand(rig.telehand_port) as tele, DeltaHand(rig.deltahand_port) as hand:
        rig.operator.play(sine_pose(amplitude_mm=4.0))
        ...

Both boards run in real time. With `wired`, the TeleHand's UART1 is the DeltaHand's
Serial1 (a pty the DeltaHand harness opens), as on the bench; without it each board's
twin port is a free pty, for host-relayed twin.
"""

from __future__ import annotations

import contextlib
import math
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from types import TracebackType
from typing import Self

from ..protocol import messages as m
from .deltahand_sim import VirtualDeltaHand
from .process import Mode
from .telehand_sim import SLIDER_PINS, SLIDER_TRAVEL_MM, VirtualTeleHand, slider_mm_to_mv

N = m.N_JOINTS
# The TeleHand's default index map (slider s drives joint MAP[s]); the operator thinks in joints.
_MAP = m.PARAMS[int(m.ParamId.CAL_JOINT_MAP)].default
assert isinstance(_MAP, tuple)
SLIDER_OF_JOINT: tuple[int, ...] = tuple(_MAP.index(j) for j in range(N))

Pose = Callable[[float], Sequence[float]]  # seconds since play() -> 12 joint positions, mm


def hold_pose(joints_mm: Sequence[float]) -> Pose:
    values = [float(v) for v in joints_mm]
    return lambda _t: values


def sine_pose(centre_mm: float = 10.0, amplitude_mm: float = 4.0, base_hz: float = 0.25) -> Pose:
    """Each joint a sine of its own frequency and phase: smooth, slow, within the limits."""

    def pose(t: float) -> list[float]:
        return [
            centre_mm + amplitude_mm * math.sin(2 * math.pi * base_hz * (1 + 0.15 * j) * t + 0.7 * j) for j in range(N)
        ]

    return pose


class ScriptedOperator:
    """A person at the TeleHand: a thread that sets every slider to a pose function of time.

    Poses are in DeltaHand joint order and mm of slider travel (the default calibration
    maps the full 0..5 V wiper range to 0..20 mm)."""

    def __init__(self, tele: VirtualTeleHand, rate_hz: float = 200.0) -> None:
        if rate_hz <= 0:
            raise ValueError("rate_hz must be > 0")
        self._tele = tele
        self._period = 1.0 / rate_hz
        self._pose: Pose | None = None
        self._t0 = 0.0
        self._lock = threading.Lock()
        self._cmd_lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None
        self.last_mm: list[float] = [0.0] * N

    def set_joints_mm(self, joints_mm: Sequence[float]) -> None:
        """Moves every slider at once, now."""
        if len(joints_mm) != N:
            raise ValueError(f"expected {N} joint positions, got {len(joints_mm)}")
        mv = [0] * 16
        for j, mm in enumerate(joints_mm):
            mv[SLIDER_PINS[SLIDER_OF_JOINT[j]]] = slider_mm_to_mv(float(mm))
        with self._cmd_lock:  # the control connection takes one command at a time
            self._tele.set_all_mv(mv)
            self.last_mm = [min(max(float(v), 0.0), SLIDER_TRAVEL_MM) for v in joints_mm]

    def play(self, pose: Pose) -> None:
        """Follows `pose` from now on (replacing any pose being played)."""
        with self._lock:
            self._pose = pose
            self._t0 = time.monotonic()
        self.set_joints_mm(pose(0.0))
        if self._thread is None:
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name="tilde-operator", daemon=True)
            self._thread.start()

    def pause(self) -> None:
        """Stops moving; the sliders stay where they are."""
        with self._lock:
            self._pose = None

    def _run(self) -> None:
        next_t = time.monotonic()
        while not self._stop.is_set():
            with self._lock:
                pose, t0 = self._pose, self._t0
            if pose is not None:
                try:
                    self.set_joints_mm(pose(time.monotonic() - t0))
                except Exception as exc:  # the harness died: stop and say why
                    self.error = exc
                    return
            next_t += self._period
            delay = next_t - time.monotonic()
            if delay < 0:
                next_t = time.monotonic()
            self._stop.wait(max(0.0, delay))

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None


class VirtualRig:
    """Both virtual boards, wired for twin mode, and a scripted operator."""

    def __init__(
        self,
        *,
        mode: Mode = "realtime",
        wired: bool = True,
        workdir: str | Path | None = None,
        operator_hz: float = 200.0,
        seed: int | None = None,
    ) -> None:
        self._tmp = tempfile.TemporaryDirectory(prefix="tilde-rig-") if workdir is None else None
        self.workdir = Path(self._tmp.name if self._tmp is not None else str(workdir))
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.wired = wired
        self.telehand_sim = VirtualTeleHand(
            mode=mode, eeprom=self.workdir / "telehand.eeprom", log=self.workdir / "telehand_sim.log"
        )
        try:
            self.deltahand_sim = VirtualDeltaHand(
                mode=mode,
                twin=f"dev:{self.telehand_sim.uart1}" if wired else "pty",
                storage=self.workdir / "deltahand.flash",
                log=self.workdir / "deltahand_sim.log",
                seed=seed,
            )
        except BaseException:
            self.telehand_sim.close()
            raise
        self.operator = ScriptedOperator(self.telehand_sim, operator_hz)

    @property
    def telehand_port(self) -> str:
        return self.telehand_sim.uart0

    @property
    def deltahand_port(self) -> str:
        return self.deltahand_sim.host

    def close(self) -> None:
        self.operator.stop()
        for sim in (self.deltahand_sim, self.telehand_sim):
            with contextlib.suppress(Exception):
                sim.close()
        if self._tmp is not None:
            self._tmp.cleanup()

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
