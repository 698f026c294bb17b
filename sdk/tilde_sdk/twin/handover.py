"""DAgger handover: while a policy drives the DeltaHand (POSITION mode, SET_TARGETS from
the host), show how far each TeleHand joint is from the hand, and give the hand to the
person only once every joint has matched within `threshold_mm` for `hold_s`.

    ho = Handover(tele, hand, mode="relay", threshold_mm=1.0, hold_s=0.5)
    ho.wait(timeout=30, on_update=lambda u: print(u.mismatch.table()))  # policy still running
    policy.stop()                                                       # no more SET_TARGETS
    engaged = ho.engage()                                               # the person drives
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

from ..clients.deltahand import DeltaHand
from ..clients.telehand import TeleHand
from .direct import DirectTwin
from .engage import Engaged, EngageProgress, TwinMode, engage, make_follower
from .errors import HandoverTimeout
from .mismatch import Mismatch, read_mismatch

# A direct link check this recent is not repeated at engage: the policy has stopped by
# then, and the hand's watchdog should not have to wait out a fresh check window.
LINK_REUSE_S = 30.0


@dataclass(frozen=True)
class HandoverUpdate:
    mismatch: Mismatch  # thresholded at threshold_mm
    held_s: float  # how long every joint has been within the threshold
    hold_s: float
    elapsed_s: float

    @property
    def matched(self) -> bool:
        return self.mismatch.ok and self.held_s >= self.hold_s


class Handover:
    """Policy -> person handover. snapshot() / updates() / wait() while the policy drives;
    engage() once the policy has stopped sending."""

    def __init__(
        self,
        tele: TeleHand,
        hand: DeltaHand,
        mode: TwinMode = "direct",
        threshold_mm: float = 1.0,
        hold_s: float = 0.5,
        *,
        hz: float = 20.0,
        **engage_kwargs: Any,
    ) -> None:
        if threshold_mm <= 0 or hold_s < 0 or hz <= 0:
            raise ValueError("threshold_mm and hz must be > 0, hold_s >= 0")
        self.tele = tele
        self.hand = hand
        self.mode: TwinMode = mode
        self.threshold_mm = threshold_mm
        self.hold_s = hold_s
        self.period_s = 1.0 / hz
        # engage's own check guards against a move between the match and the switch.
        engage_kwargs.setdefault("max_mismatch_mm", 2.0 * threshold_mm)
        self.engage_kwargs = engage_kwargs
        self.follower = make_follower(tele, hand, mode)
        self._since: float | None = None
        self._last_t = 0.0
        self._last: HandoverUpdate | None = None

    def snapshot(self) -> Mismatch:
        """TeleHand against the DeltaHand's measured pose, per joint, now."""
        return read_mismatch(self.tele, self.hand, self.threshold_mm)

    def _update(self, t0: float) -> HandoverUpdate:
        snap = self.snapshot()
        now = snap.host_time
        if not snap.ok:
            self._since = None
        elif self._since is None or now - self._last_t > 3 * self.period_s:
            self._since = now  # a gap in observation restarts the hold
        self._last_t = now
        held = now - self._since if self._since is not None else 0.0
        self._last = HandoverUpdate(snap, held, self.hold_s, now - t0)
        return self._last

    def updates(self) -> Iterator[HandoverUpdate]:
        """One update per period, forever (break out of it)."""
        t0 = next_t = time.monotonic()
        while True:
            yield self._update(t0)
            next_t += self.period_s
            time.sleep(max(0.0, next_t - time.monotonic()))

    def wait(self, timeout: float, on_update: Callable[[HandoverUpdate], None] | None = None) -> HandoverUpdate:
        """Returns the first matched update; HandoverTimeout (with the last table) after `timeout`.
        In direct mode the twin link is checked first (TwinLinkError), while the policy drives."""
        t0 = time.monotonic()
        if isinstance(self.follower, DirectTwin):
            self.follower.prepare(reuse_s=LINK_REUSE_S)
        for u in self.updates():
            if on_update is not None:
                on_update(u)
            if u.matched:
                return u
            if time.monotonic() - t0 > timeout:
                raise HandoverTimeout(timeout, self.hold_s, u.mismatch, self.threshold_mm)
        raise AssertionError("unreachable")  # pragma: no cover

    def engage(self, timeout: float = 0.0, on_progress: Callable[[EngageProgress], None] | None = None) -> Engaged:
        """Hands the DeltaHand to the person: waits (up to `timeout`) unless the last update
        was a match, then the safe engage (a short ramp) into direct or relayed following.
        The policy must have stopped sending SET_TARGETS."""
        last = self._last
        fresh = last is not None and last.matched and time.monotonic() - self._last_t <= 3 * self.period_s
        if not fresh:
            self.wait(timeout)
        return engage(
            self.tele,
            self.hand,
            self.mode,
            follower=self.follower,
            on_progress=on_progress,
            link_reuse_s=LINK_REUSE_S,
            **self.engage_kwargs,
        )
