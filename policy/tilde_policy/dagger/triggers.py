"""What tells a DAgger session to pause the policy and give the hand to the person, and
to give it back: keys (the recorder's KeySource) and a TeleHand gesture.

| key                      | policy running       | handover (matching) | correction                          |
|--------------------------|----------------------|---------------------|-------------------------------------|
| NEXT (n, right arrow)    | take over            | -                   | give back (the correction is saved) |
| DISCARD (d), RERECORD (r, left arrow) | -       | cancel: resume      | give back, throw the correction away|
| STOP (q, Esc)            | end the session      | end the session     | save the correction, end            |

The gesture: one chosen TeleHand joint pushed to the far end of its slider (at or past
`threshold_mm`, default 19.5 of the 20 mm travel) and held there for `hold_s`. That
stretch of travel lies beyond the DeltaHand's default TARGET_MAX_UM (19 mm), so during a
correction the gesture only parks that joint at its limit. It takes over while the policy
runs and gives back during a correction; after firing, the slider must come back under
the threshold before it fires again (one push, one event).
"""

from __future__ import annotations

import enum
import time
from typing import Literal, Protocol

from tilde_sdk.clients.telehand import TeleHand
from tilde_sdk.protocol import messages as m
from tilde_sdk.recorder.keys import EpisodeKey, KeySource

Phase = Literal["policy", "handover", "correction"]


class DaggerEvent(enum.Enum):
    TAKE_OVER = "take_over"  # pause the policy, start the handover
    GIVE_BACK = "give_back"  # end the correction (saved), resume the policy
    DISCARD = "discard"  # end the correction and throw it away, or cancel a handover
    STOP = "stop"  # end the session (a correction under way is saved)


class Trigger(Protocol):
    """Polled by the session in each phase; never blocks."""

    @property
    def name(self) -> str: ...

    def poll(self, phase: Phase) -> DaggerEvent | None: ...


class KeyTrigger:
    """Episode keys (TerminalKeys, QueueKeys, a pedal...) read as DAgger events (table above)."""

    name = "key"

    def __init__(self, keys: KeySource) -> None:
        self.keys = keys

    def poll(self, phase: Phase) -> DaggerEvent | None:
        # Keys that mean nothing in this phase are dropped, not kept for the next one: a
        # stray NEXT while matching must not give the hand back the moment it is taken.
        key = self.keys.poll()
        if key is EpisodeKey.STOP:
            return DaggerEvent.STOP
        if key is EpisodeKey.NEXT:
            return {"policy": DaggerEvent.TAKE_OVER, "correction": DaggerEvent.GIVE_BACK}.get(phase)
        if key in (EpisodeKey.DISCARD, EpisodeKey.RERECORD) and phase != "policy":
            return DaggerEvent.DISCARD
        return None


class GestureTrigger:
    """One TeleHand joint held at or past `threshold_mm` for `hold_s` (module doc)."""

    name = "gesture"

    def __init__(
        self,
        tele: TeleHand,
        joint: int = 0,
        threshold_mm: float = 19.5,
        hold_s: float = 1.0,
        *,
        max_age_s: float = 0.2,
    ) -> None:
        if not 0 <= joint < m.N_JOINTS:
            raise ValueError(f"joint must be in 0..{m.N_JOINTS - 1}, got {joint}")
        if hold_s < 0 or max_age_s <= 0:
            raise ValueError("hold_s must be >= 0 and max_age_s > 0")
        self.tele = tele
        self.joint = joint
        self.threshold_mm = threshold_mm
        self.hold_s = hold_s
        self.max_age_s = max_age_s
        self._since: float | None = None
        self._armed = True
        self.fired_since: float | None = None  # host time the last fired gesture began

    def held_s(self) -> float:
        """How long the joint has been past the threshold (0 when it is not, or disarmed)."""
        return time.monotonic() - self._since if self._since is not None else 0.0

    def poll(self, phase: Phase) -> DaggerEvent | None:
        rec = self.tele.latest_received(m.Sliders)
        now = time.monotonic()
        if rec is None or now - rec.host_time > self.max_age_s:
            self._since = None  # no fresh reading: a hold cannot be vouched for
            return None
        msg = rec.message
        assert isinstance(msg, m.Sliders)
        if msg.joint_um[self.joint] / 1000.0 < self.threshold_mm:
            self._since, self._armed = None, True
            return None
        if not self._armed:
            return None
        if self._since is None:
            self._since = now
        if now - self._since < self.hold_s:
            return None
        event = {"policy": DaggerEvent.TAKE_OVER, "correction": DaggerEvent.GIVE_BACK}.get(phase)
        if event is not None:  # while matching the gesture means nothing, and stays armed
            self.fired_since, self._since, self._armed = self._since, None, False
        return event


class AnyTrigger:
    """The first event any of `triggers` gives; all are polled each time, so each keeps its
    own state (a gesture's hold) current. `last` names the one that fired."""

    name = "any"

    def __init__(self, *triggers: Trigger) -> None:
        if not triggers:
            raise ValueError("AnyTrigger needs at least one trigger")
        self.triggers = triggers
        self.last: str | None = None

    def poll(self, phase: Phase) -> DaggerEvent | None:
        found: DaggerEvent | None = None
        for t in self.triggers:
            event = t.poll(phase)
            if event is not None and found is None:
                found, self.last = event, t.name
        return found
