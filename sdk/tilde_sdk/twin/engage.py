"""Safe engage (as GELLO does it): refuse a large mismatch, else ramp the DeltaHand to
the TeleHand's live pose in bounded steps, and hand over to following only once every
joint is there.

Default `max_mismatch_mm` 4 mm: a fifth of the 20 mm stroke. A person who has looked at
the hand parks each slider well within 1-2 mm of it, so 4 mm catches a slider forgotten
at an end or a wrong calibration; yet a mismatch the check lets through takes at most
160 ms to ramp at the default 0.25 mm per 10 ms tick (25 mm/s, half the board's default
slew limit, so the ramp, not the board, bounds every step).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from ..clients.deltahand import DeltaHand
from ..clients.telehand import TeleHand
from ..errors import TildeError
from ..protocol import messages as m
from .direct import DirectTwin
from .errors import EngageRefused, EngageTimeout
from .link_report import TwinLinkReport
from .mismatch import Mismatch, fresh, read_mismatch
from .relay import Relay

DEFAULT_MAX_MISMATCH_MM = 4.0
DEFAULT_MAX_STEP_MM = 0.25
DEFAULT_TICK_HZ = 100.0
DEFAULT_ENGAGED_TOL_MM = 0.5

TwinMode = Literal["direct", "relay"]
Phase = Literal["link", "check", "ramp", "following"]
Follower = DirectTwin | Relay


@dataclass(frozen=True)
class EngageProgress:
    """One step of engage, for a progress display. `mismatch` is TeleHand against the
    DeltaHand's measured pose, thresholded at engaged_tol_mm."""

    phase: Phase
    elapsed_s: float
    tick: int
    mismatch: Mismatch
    target_mm: tuple[float, ...]  # the ramp's latest commanded targets
    remaining_mm: float  # largest |TeleHand (clipped to limits) - target|
    link: TwinLinkReport | None = None


@dataclass(frozen=True)
class EngageReport:
    mode: TwinMode
    initial: Mismatch
    final: Mismatch
    ticks: int
    ramp_s: float
    largest_step_mm: float
    link: TwinLinkReport | None


class Engaged:
    """The DeltaHand following the TeleHand. stop() ends it; usable as a context manager."""

    def __init__(self, follower: Follower, report: EngageReport) -> None:
        self.follower = follower
        self.report = report

    @property
    def mode(self) -> TwinMode:
        return self.report.mode

    def stop(self, *, idle: bool = False) -> None:
        self.follower.stop(idle=idle)

    def __enter__(self) -> Engaged:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def make_follower(tele: TeleHand, hand: DeltaHand, mode: TwinMode) -> Follower:
    if mode == "direct":
        return DirectTwin(tele, hand)
    if mode == "relay":
        return Relay(tele, hand)
    raise ValueError(f"mode must be 'direct' or 'relay', got {mode!r}")


def engage(
    tele: TeleHand,
    hand: DeltaHand,
    mode: TwinMode = "direct",
    *,
    max_mismatch_mm: float = DEFAULT_MAX_MISMATCH_MM,
    max_step_mm: float = DEFAULT_MAX_STEP_MM,
    tick_hz: float = DEFAULT_TICK_HZ,
    engaged_tol_mm: float = DEFAULT_ENGAGED_TOL_MM,
    timeout_s: float = 5.0,
    on_progress: Callable[[EngageProgress], None] | None = None,
    follower: Follower | None = None,
    link_reuse_s: float = 0.0,
) -> Engaged:
    """Checks, ramps and hands over. Raises TwinLinkError (direct, before anything moves),
    EngageRefused (nothing moved), EngageTimeout (the hand holds where the ramp left it).
    A `follower` whose link check is younger than `link_reuse_s` is not checked again."""
    if max_step_mm <= 0 or tick_hz <= 0 or engaged_tol_mm <= 0:
        raise ValueError("max_step_mm, tick_hz and engaged_tol_mm must be > 0")
    fol = follower if follower is not None else make_follower(tele, hand, mode)
    if fol.mode != mode:
        raise ValueError(f"follower is {fol.mode!r}, mode is {mode!r}")
    t0 = time.monotonic()
    notify = on_progress or (lambda _p: None)
    # Configure the follow path first: a dead twin link refuses before any motion.
    link = fol.prepare(reuse_s=link_reuse_s) if isinstance(fol, DirectTwin) else None
    if isinstance(fol, Relay):
        fol.configure()
    try:
        initial = read_mismatch(tele, hand, max_mismatch_mm)
        start = np.asarray(initial.hand_mm)
        notify(EngageProgress("check", time.monotonic() - t0, 0, initial, tuple(start), initial.max_abs_mm, link))
        if initial.over():
            raise EngageRefused(initial, max_mismatch_mm)
        ticks, largest, final = _ramp(
            tele, hand, start, max_step_mm, tick_hz, engaged_tol_mm, timeout_s, t0, notify, link
        )
        if isinstance(fol, DirectTwin):
            fol.follow()
        else:
            fol.start()
    except BaseException:
        _undo(fol)
        raise
    ramp_s = time.monotonic() - t0
    notify(EngageProgress("following", ramp_s, ticks, final, final.tele_mm, 0.0, link))
    return Engaged(fol, EngageReport(mode, initial, final, ticks, ramp_s, largest, link))


def _undo(fol: Follower) -> None:
    """Leaves the follow path as engage found it (the DeltaHand's mode is left alone)."""
    try:
        if isinstance(fol, DirectTwin):
            fol.tele.set_twin(False)
        else:
            fol.stop()
    except TildeError:
        pass


def _ramp(
    tele: TeleHand,
    hand: DeltaHand,
    start: npt.NDArray[np.float64],
    max_step: float,
    tick_hz: float,
    tol: float,
    timeout_s: float,
    t0: float,
    notify: Callable[[EngageProgress], None],
    link: TwinLinkReport | None,
) -> tuple[int, float, Mismatch]:
    """POSITION mode from where the hand is, then one bounded step per tick toward the live
    TeleHand pose until the targets are there and every measured joint is within `tol`."""
    period = 1.0 / tick_hz
    watchdog_s = hand.get_param("WATCHDOG_MS") / 1000.0
    if period > watchdog_s / 2:
        raise ValueError(f"tick_hz {tick_hz:g} is too slow for the DeltaHand's {watchdog_s * 1000:.0f} ms watchdog")
    lim = hand.limits()
    lo, hi = np.asarray(lim.min_mm), np.asarray(lim.max_mm)
    cur = np.clip(start, lo, hi)
    hand.set_targets(cur, clip=True)
    hand.enter_mode(m.Mode.POSITION)
    deadline = t0 + timeout_s
    next_t = time.monotonic()
    ticks, largest = 0, 0.0
    while True:
        goal = np.clip(np.asarray(fresh(tele, m.Sliders).joint_um, dtype=np.float64) / 1000.0, lo, hi)
        step = np.clip(goal - cur, -max_step, max_step)
        cur = cur + step
        hand.set_targets(cur, clip=True)
        ticks += 1
        largest = max(largest, float(np.max(np.abs(step))))
        pos = tuple(v / 1000.0 for v in fresh(hand, m.JointState).position_um)
        mis = Mismatch(tuple(float(v) for v in goal), pos, tol, time.monotonic())
        remaining = float(np.max(np.abs(goal - cur)))
        notify(EngageProgress("ramp", time.monotonic() - t0, ticks, mis, tuple(float(v) for v in cur), remaining, link))
        if remaining < 1e-6 and mis.ok:
            return ticks, largest, mis
        if time.monotonic() > deadline:
            what = "the targets did not reach the TeleHand's pose" if remaining >= 1e-6 else "the hand did not settle"
            raise EngageTimeout(what, timeout_s, mis, tol)
        next_t += period
        delay = next_t - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        else:
            next_t = time.monotonic()
