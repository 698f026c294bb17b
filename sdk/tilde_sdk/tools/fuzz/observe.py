"""What the reader thread sees during a run: the board's clock, the stream frames of each
phase, every target checked against the limits, faults, CONFIG_VALUEs and NACKs."""

from __future__ import annotations

import threading
from collections.abc import Callable

from ...link.device import Device
from ...link.subscriptions import Received
from ...protocol import Message
from ...protocol import messages as m
from .report import FuzzReport

# The phases a run goes through; frames are kept for the two whose rates are compared.
RATED = ("baseline", "fuzz")


class BoardClock:
    """The board's time from the stream's mcu_time_us, unwrapped, in seconds."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._last_raw: int | None = None
        self._us = 0

    def feed(self, raw: int) -> float:
        with self._lock:
            if self._last_raw is not None:
                d = (raw - self._last_raw) & 0xFFFFFFFF
                if d < 0x80000000:
                    self._us += d
            self._last_raw = raw
            return self._us / 1e6

    def now(self) -> float:
        with self._lock:
            return self._us / 1e6


class Observer:
    """The run's callbacks on the reader thread, and what they saw. The phase ('setup',
    'baseline', 'fuzz', 'after') says where each observation belongs."""

    def __init__(self, report: FuzzReport, stream: type[Message], limits: list[tuple[int, int]] | None) -> None:
        self.clock = BoardClock()
        self._report = report
        self._stream = stream
        self._limits = limits
        self._lock = threading.Lock()
        self._phase = "setup"
        self.frames: dict[str, list[tuple[float, float]]] = {p: [] for p in RATED}  # (board s, host s)
        self.faults: list[str] = []
        self.config_values: list[m.ConfigValue] = []  # seen while fuzzing
        self.nacks = 0  # while fuzzing

    def subscribe(self, device: Device) -> list[Callable[[], None]]:
        """Subscribes the callbacks; returns their unsubscribes."""
        return [
            device.subscribe(self._stream, self._on_stream),
            device.subscribe(m.Fault, self._on_fault),
            device.subscribe(m.ConfigValue, self._on_config),
            device.subscribe(m.Nack, self._on_nack),
        ]

    def enter(self, phase: str) -> None:
        with self._lock:
            self._phase = phase

    def frames_of(self, phase: str) -> list[tuple[float, float]]:
        """A copy of the phase's frames so far (the reader thread may be adding to them)."""
        with self._lock:
            return list(self.frames[phase])

    def rate(self, phase: str) -> tuple[float, float]:
        """The stream's frames per board second and per host second in `phase`."""
        samples = self.frames_of(phase)
        if len(samples) < 2:
            return 0.0, 0.0
        b = samples[-1][0] - samples[0][0]
        h = samples[-1][1] - samples[0][1]
        n = len(samples) - 1
        return (n / b if b > 0 else 0.0), (n / h if h > 0 else 0.0)

    def _on_stream(self, rec: Received) -> None:
        msg = rec.message
        t = self.clock.feed(int(getattr(msg, "mcu_time_us", 0)))
        with self._lock:
            ph = self._phase
            if ph in self.frames:
                self.frames[ph].append((t, rec.host_time))
            if ph in RATED and isinstance(msg, m.JointState):
                self._check_targets(msg)

    def _check_targets(self, msg: m.JointState) -> None:
        # Only POSITION and TWIN hold the targets the limits clamp.
        if self._limits is None or msg.mode not in (int(m.Mode.POSITION), int(m.Mode.TWIN)):
            return
        r = self._report
        r.targets_checked += 1
        for j, tgt in enumerate(msg.target_um):
            lo, hi = self._limits[j]
            if not lo <= tgt <= hi:
                r.target_violations += 1
                if not r.first_violation:
                    r.first_violation = f"joint {j} target {tgt} outside {lo}..{hi} at {msg.mcu_time_us} us"

    def _on_fault(self, rec: Received) -> None:
        f = rec.message
        assert isinstance(f, m.Fault)
        try:
            name = m.FaultCode(f.fault).name
        except ValueError:
            name = str(f.fault)
        with self._lock:
            self.faults.append(f"{name} joint {f.joint} detail {f.detail}")

    def _on_config(self, rec: Received) -> None:
        assert isinstance(rec.message, m.ConfigValue)
        with self._lock:
            if self._phase == "fuzz":
                self.config_values.append(rec.message)

    def _on_nack(self, _: Received) -> None:
        with self._lock:
            if self._phase == "fuzz":
                self.nacks += 1
