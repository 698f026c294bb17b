"""The twin package's exceptions; all are TildeError."""

from __future__ import annotations

from ..errors import TildeError
from .link_report import TwinLinkReport
from .mismatch import Mismatch


class TwinError(TildeError):
    """Base of the twin package's errors."""


class TwinLinkError(TwinError):
    """The TeleHand -> DeltaHand UART is dead or unhealthy; `report` holds what was measured."""

    def __init__(self, message: str, report: TwinLinkReport) -> None:
        super().__init__(message)
        self.report = report


class EngageRefused(TwinError):
    """The poses differ too much to engage; `mismatch` holds both poses per joint."""

    def __init__(self, mismatch: Mismatch, limit_mm: float) -> None:
        joints = ", ".join(str(j) for j in mismatch.over(limit_mm))
        super().__init__(
            f"engage refused: joints {joints} differ by more than {limit_mm:g} mm "
            f"(worst {mismatch.max_abs_mm:.2f} mm); move the TeleHand to the DeltaHand's pose\n"
            + mismatch.table(limit_mm)
        )
        self.mismatch = mismatch
        self.limit_mm = limit_mm


class EngageTimeout(TwinError):
    """The ramp did not converge in time (the person kept moving away)."""

    def __init__(self, what: str, timeout_s: float, mismatch: Mismatch, tol_mm: float) -> None:
        super().__init__(f"engage timed out after {timeout_s:g} s: {what}\n" + mismatch.table(tol_mm))
        self.mismatch = mismatch
        self.timeout_s = timeout_s


class HandoverTimeout(TwinError):
    """The TeleHand did not match the DeltaHand within the threshold for the hold time in time."""

    def __init__(self, timeout_s: float, hold_s: float, mismatch: Mismatch, threshold_mm: float) -> None:
        over = mismatch.over(threshold_mm)
        which = f"joints {', '.join(map(str, over))} still off" if over else "matched, but not for long enough"
        super().__init__(
            f"handover timed out after {timeout_s:g} s waiting for every joint within {threshold_mm:g} mm "
            f"for {hold_s:g} s: {which}\n" + mismatch.table(threshold_mm)
        )
        self.mismatch = mismatch
        self.timeout_s = timeout_s


class RelayError(TwinError):
    """The host relay cannot run (stream too slow, board refused a setting)."""
