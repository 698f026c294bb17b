"""Per-joint comparison of the TeleHand's and the DeltaHand's poses, and its table."""

from __future__ import annotations

import time
from dataclasses import dataclass

from ..clients.deltahand import JOINTS_PER_FINGER, DeltaHand
from ..clients.telehand import TeleHand
from ..link.device import Device
from ..link.subscriptions import M
from ..protocol import messages as m


@dataclass(frozen=True)
class MismatchRow:
    """One joint: where the TeleHand says it should be and where the DeltaHand is."""

    joint: int
    finger: int
    actuator: int
    tele_mm: float
    hand_mm: float
    mismatch_mm: float  # tele - hand
    ok: bool


@dataclass(frozen=True)
class Mismatch:
    """Both poses (DeltaHand joint order, mm) at one moment."""

    tele_mm: tuple[float, ...]
    hand_mm: tuple[float, ...]
    threshold_mm: float
    host_time: float = 0.0

    @property
    def mismatch_mm(self) -> tuple[float, ...]:
        return tuple(t - h for t, h in zip(self.tele_mm, self.hand_mm, strict=True))

    @property
    def max_abs_mm(self) -> float:
        return max(abs(d) for d in self.mismatch_mm)

    def over(self, threshold_mm: float | None = None) -> tuple[int, ...]:
        """Joints whose mismatch exceeds `threshold_mm` (this snapshot's threshold by default)."""
        lim = self.threshold_mm if threshold_mm is None else threshold_mm
        return tuple(j for j, d in enumerate(self.mismatch_mm) if abs(d) > lim)

    @property
    def ok(self) -> bool:
        return not self.over()

    def rows(self, threshold_mm: float | None = None) -> list[MismatchRow]:
        lim = self.threshold_mm if threshold_mm is None else threshold_mm
        return [
            MismatchRow(j, j // JOINTS_PER_FINGER, j % JOINTS_PER_FINGER, t, h, t - h, abs(t - h) <= lim)
            for j, (t, h) in enumerate(zip(self.tele_mm, self.hand_mm, strict=True))
        ]

    def table(self, threshold_mm: float | None = None) -> str:
        """A fixed-width table, one line per joint; joints beyond the threshold are marked."""
        lim = self.threshold_mm if threshold_mm is None else threshold_mm
        lines = [f"joint finger.act  TeleHand mm  DeltaHand mm  mismatch mm  (limit {lim:g} mm)"]
        for r in self.rows(lim):
            mark = "" if r.ok else "  <-- too far"
            lines.append(
                f"{r.joint:>5} {r.finger:>6}.{r.actuator}  {r.tele_mm:>11.2f}  {r.hand_mm:>12.2f}  "
                f"{r.mismatch_mm:>+11.2f}{mark}"
            )
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.table()


def fresh(dev: Device, kind: type[M], max_age_s: float = 0.05, timeout: float = 1.0) -> M:
    """The latest `kind` message if it arrived within `max_age_s`, else the next one."""
    rec = dev.latest_received(kind)
    if rec is not None and time.monotonic() - rec.host_time <= max_age_s:
        return rec.message  # type: ignore[return-value]
    return dev.wait_for(kind, timeout=timeout)


def read_mismatch(tele: TeleHand, hand: DeltaHand, threshold_mm: float, timeout: float = 1.0) -> Mismatch:
    """The TeleHand's current pose against the DeltaHand's measured one (both fresh)."""
    t = fresh(tele, m.Sliders, timeout=timeout).joint_um
    h = fresh(hand, m.JointState, timeout=timeout).position_um
    return Mismatch(tuple(v / 1000.0 for v in t), tuple(v / 1000.0 for v in h), threshold_mm, time.monotonic())
