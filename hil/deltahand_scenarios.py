"""Scenarios on the DeltaHand shared by the SIL tests and bench/deltahand.py: each
drives a board through the SDK over its serial port and returns what it measured.

On the virtual DeltaHand (lockstep) simulated time only moves when the scenario
says so, so the figures are exact and repeatable."""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from tilde_sdk.link.device import Device
from tilde_sdk.protocol import messages as m

from .deltahand_rig import DeltaHandRig

N = m.N_JOINTS
Trajectory = Callable[[float], Sequence[float]]  # seconds -> 12 targets in um


class StateLog:
    """Every JOINT_STATE the device receives, in order."""

    def __init__(self, dev: Device) -> None:
        self._lock = threading.Lock()
        self.states: list[m.JointState] = []
        self.faults: list[m.Fault] = []
        self._unsub = dev.subscribe(m.JointState, self._on_state)
        self._unsub_f = dev.subscribe(m.Fault, self._on_fault)

    def _on_state(self, r: object) -> None:
        msg = r.message  # type: ignore[attr-defined]
        assert isinstance(msg, m.JointState)
        with self._lock:
            self.states.append(msg)

    def _on_fault(self, r: object) -> None:
        msg = r.message  # type: ignore[attr-defined]
        assert isinstance(msg, m.Fault)
        with self._lock:
            self.faults.append(msg)

    def snapshot(self) -> list[m.JointState]:
        with self._lock:
            return list(self.states)

    def wait_until(self, mcu_us: int, timeout_s: float = 5.0) -> list[m.JointState]:
        """The log once a state stamped at or after `mcu_us` (MCU clock) has arrived."""
        deadline = time.monotonic() + timeout_s
        while True:
            s = self.snapshot()
            if s and s[-1].mcu_time_us >= mcu_us:
                return s
            if time.monotonic() > deadline:
                last = s[-1].mcu_time_us if s else None
                raise TimeoutError(f"no JOINT_STATE at or after {mcu_us} us (last {last})")
            time.sleep(0.002)

    def close(self) -> None:
        self._unsub()
        self._unsub_f()


def targets(values: Sequence[float]) -> m.SetTargets:
    return m.SetTargets(tuple(round(v) for v in values))


def now_us(rig: DeltaHandRig) -> int:
    return rig.need_sim().time_us()


def stream(rig: DeltaHandRig, dev: Device, traj: Trajectory, seconds: float, dt_us: int = 2000) -> tuple[int, int]:
    """Sends traj(t) every dt_us of simulated time for `seconds`; returns (start, end) in sim us."""
    t0 = now_us(rig)
    steps = int(seconds * 1e6 / dt_us)
    for k in range(steps):
        dev.send(targets(traj(k * dt_us / 1e6)))
        rig.run_us(dt_us)
    return t0, t0 + steps * dt_us


def hold(rig: DeltaHandRig, dev: Device, values: Sequence[float], seconds: float, dt_us: int = 20000) -> None:
    stream(rig, dev, lambda _t: values, seconds, dt_us)


def enter_position(rig: DeltaHandRig, dev: Device) -> None:
    rig.run_us(20_000)  # a board answers BUSY until its first control cycle has read the joints
    rig.call(dev.clear_faults)
    rig.call(dev.set_mode, m.Mode.POSITION)


# ---- step response -------------------------------------------------------------------

@dataclass(frozen=True)
class StepResult:
    settle_s: list[float]       # per joint: time to stay within 2 % of the step
    overshoot_pct: list[float]  # per joint, of the step size
    final_err_um: list[float]


def step_response(
    rig: DeltaHandRig, dev: Device, lo_um: int = 0, hi_um: int = 10000, seconds: float = 1.5
) -> StepResult:
    """A lo -> hi step on every joint at once (limits opened to the whole stroke)."""
    for j in range(N):
        rig.call(dev.set_param, "TARGET_MIN_UM", 0, j)
    log = StateLog(dev)
    try:
        enter_position(rig, dev)
        hold(rig, dev, [lo_um] * N, 1.0)
        t0, t1 = stream(rig, dev, lambda _t: [hi_um] * N, seconds, dt_us=20000)
        states = [s for s in log.wait_until(t1 - 10000) if t0 <= s.mcu_time_us <= t1]
    finally:
        log.close()
    step = hi_um - lo_um
    band = 0.02 * step
    settle: list[float] = []
    over: list[float] = []
    final: list[float] = []
    for j in range(N):
        pos = [(s.mcu_time_us, s.position_um[j]) for s in states]
        last_out = t0
        for t, p in pos:
            if abs(p - hi_um) > band:
                last_out = t
        settle.append((last_out - t0) / 1e6)
        over.append(max(0.0, max(p for _, p in pos) - hi_um) / step * 100.0)
        final.append(abs(pos[-1][1] - hi_um))
    return StepResult(settle, over, final)


# ---- tracking -------------------------------------------------------------------------

TRACK_CENTER_UM = 10000.0
# A TeleHand-like motion: a slow sweep plus a 2 Hz component. Peak speed per joint is
# 2*pi*(0.5*3000 + 2.0*600) = 17 mm/s at most, within the modelled actuator's 28 mm/s.
TRACK_COMPONENTS: tuple[tuple[float, float], ...] = ((0.5, 3000.0), (2.0, 600.0))


def tracking_trajectory(t: float) -> list[float]:
    out = []
    for j in range(N):
        v = TRACK_CENTER_UM
        for i, (f, a) in enumerate(TRACK_COMPONENTS):
            v += a * math.sin(2 * math.pi * f * t + 0.7 * j + 1.3 * i)
        out.append(v)
    return out


def tracking_peak_speed_mm_s(dt: float = 1e-4, seconds: float = 4.0) -> float:
    peak = 0.0
    prev = tracking_trajectory(0.0)
    for k in range(1, int(seconds / dt)):
        cur = tracking_trajectory(k * dt)
        peak = max(peak, max(abs(c - p) for c, p in zip(cur, prev, strict=True)) / dt / 1000.0)
        prev = cur
    return peak


@dataclass(frozen=True)
class TrackResult:
    rms_mm: float            # all joints together
    rms_per_joint_mm: list[float]
    max_mm: float
    samples: int


def tracking(rig: DeltaHandRig, dev: Device, seconds: float = 6.0, dt_us: int = 1000) -> TrackResult:
    """Streams the trajectory at 1 kHz (as the twin link does) and compares each
    JOINT_STATE position with the trajectory at that state's time. The first second
    (the approach from rest) is left out."""
    log = StateLog(dev)
    try:
        enter_position(rig, dev)
        hold(rig, dev, tracking_trajectory(0.0), 1.0)
        t0, t1 = stream(rig, dev, tracking_trajectory, seconds + 1.0, dt_us)
        states = [s for s in log.wait_until(t1 - 10000) if t0 + 1_000_000 <= s.mcu_time_us <= t1]
    finally:
        log.close()
    sq = [0.0] * N
    worst = 0.0
    for s in states:
        ref = tracking_trajectory((s.mcu_time_us - t0) / 1e6)
        for j in range(N):
            e = (s.position_um[j] - ref[j]) / 1000.0
            sq[j] += e * e
            worst = max(worst, abs(e))
    n = max(1, len(states))
    per = [math.sqrt(x / n) for x in sq]
    return TrackResult(math.sqrt(sum(sq) / (n * N)), per, worst, len(states))
