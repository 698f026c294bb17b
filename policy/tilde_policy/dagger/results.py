"""What a DAgger session tells: a status for a display at every event, and its result (each policy
segment, each correction with its timings, what ended the session)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from tilde_policy.dagger.triggers import Phase
from tilde_policy.runner import RunResult
from tilde_sdk.twin import HandoverUpdate

StatusPhase = Phase | Literal["done"]
Event = Literal[
    "policy",
    "tick",
    "paused",
    "handover",
    "engaged",
    "saved",
    "discarded",
    "cancelled",
    "resumed",
    "warning",
    "stopped",
]
StoppedBy = Literal["stop", "time limit", "disconnected", "error", "interrupted"]


@dataclass(frozen=True)
class DaggerStatus:
    """Progress for a display (on the session's thread)."""

    event: Event
    phase: StatusPhase
    elapsed_s: float  # in this phase
    corrections: int  # saved so far
    handover: HandoverUpdate | None = None  # while matching: the per-joint mismatch
    samples: Mapping[str, int] = field(default_factory=dict)  # while a correction records
    message: str = ""


@dataclass(frozen=True)
class PolicySegment:
    """One stretch of the policy driving, from runner start to runner stop (host monotonic s)."""

    started_at: float
    stopped_at: float
    result: RunResult
    sends: int  # SET_TARGETS the runner sent
    first_send: float  # host time of its first send (nan: none)
    last_send: float
    ended_by: str  # take over | stop | time limit | runner | disconnected | interrupted

    @property
    def duration_s(self) -> float:
        return self.stopped_at - self.started_at


@dataclass(frozen=True)
class Correction:
    """One correction: the pause, the match, the person's segment (host monotonic s)."""

    path: Path  # where it is now (under discarded/ if thrown away)
    index: int
    kept: bool
    complete: bool
    end_reason: str
    paused_at: float  # the runner had stopped: the hand held its pose
    matched_at: float  # the handover's match
    engaged_at: float  # engage returned: the person drives
    started_at: float  # recording started
    ended_at: float  # recording stopped
    released_at: float  # the twin stopped: the hand holds again
    engage_ramp_s: float
    engage_initial_mm: float  # worst joint mismatch engage found
    samples: Mapping[str, int]
    rate_ok: bool | None

    @property
    def handover_s(self) -> float:
        """From the pause to the match: how long the person took to match the hand."""
        return self.matched_at - self.paused_at

    @property
    def duration_s(self) -> float:
        return self.ended_at - self.started_at


@dataclass
class DaggerResult:
    root: Path
    corrections: list[Correction] = field(default_factory=list)  # saved and discarded, in order
    segments: list[PolicySegment] = field(default_factory=list)
    cancelled: list[str] = field(default_factory=list)  # handovers that ended without a correction, why
    runner_stops: list[str] = field(default_factory=list)  # the runner stopping by itself, why
    stopped_by: StoppedBy = "stop"
    error: str | None = None

    @property
    def saved(self) -> list[Path]:
        return [c.path for c in self.corrections if c.kept]

    @property
    def discarded(self) -> list[Path]:
        return [c.path for c in self.corrections if not c.kept]

    def summary(self) -> str:
        policy_s = sum(s.duration_s for s in self.segments)
        kept = [c for c in self.corrections if c.kept]
        corr_s = sum(c.duration_s for c in kept)
        handover = [c.handover_s for c in self.corrections]
        hand_txt = f", match took {np.median(handover):.1f} s (median)" if handover else ""
        return (
            f"{len(kept)} correction(s) saved ({corr_s:.1f} s), {len(self.discarded)} discarded, "
            f"{len(self.cancelled)} handover(s) cancelled; policy ran {policy_s:.1f} s in {len(self.segments)} "
            f"segment(s){hand_txt}; stopped by {self.stopped_by}" + (f": {self.error}" if self.error else "")
        )
