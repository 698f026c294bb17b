"""What a run measured: inference latency, late chunks, stalls, send rate, clipping."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class RunStats:
    duration_s: float
    chunks: int
    latency_ms_p50: float
    latency_ms_p95: float
    latency_ms_max: float
    first_latency_ms: float  # the first (synchronous, warm-up) inference
    late_chunks: int  # arrived after the previous chunk's execution window had ended
    stalls: int  # times the hand ran out of planned actions and held the last one
    stall_s: float
    sends: int
    send_hz: float
    clipped_sends: int  # targets with at least one joint clipped to the board's limits
    lead_steps: int  # how early (policy steps) the last chunk was asked for
    max_state_age_ms: float
    max_frame_age_ms: float

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def __str__(self) -> str:
        return (
            f"{self.chunks} chunks in {self.duration_s:.1f} s, latency p50 {self.latency_ms_p50:.1f} / "
            f"p95 {self.latency_ms_p95:.1f} / max {self.latency_ms_max:.1f} ms (first {self.first_latency_ms:.0f} ms), "
            f"{self.late_chunks} late, {self.stalls} stalls ({self.stall_s * 1e3:.0f} ms), "
            f"{self.sends} sends at {self.send_hz:.0f} Hz, {self.clipped_sends} clipped"
        )


def percentile_ms(latencies_s: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(latencies_s) * 1e3, q)) if latencies_s else float("nan")
