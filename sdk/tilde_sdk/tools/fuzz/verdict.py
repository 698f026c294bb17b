"""The verdict: what must hold after a run, checked against its report."""

from __future__ import annotations

from .model import COUNTERS, STATS_FIELDS
from .report import FuzzReport


def judge(r: FuzzReport, min_rate_ratio: float) -> None:
    """Appends to r.failures each thing that did not hold (the package doc lists them)."""
    f = r.failures
    if r.rate_before_hz <= 0:
        f.append(f"no {r.stream} stream before the fuzz")
    elif r.rate_during_hz < min_rate_ratio * r.rate_before_hz:
        f.append(f"{r.stream} fell to {r.rate_during_hz:.1f} Hz from {r.rate_before_hz:.1f} Hz")
    if r.lost_during > 0.01 * max(1, r.frames_during):
        f.append(f"{r.lost_during} frames lost by sequence number during the fuzz")
    if r.ping_failures:
        f.append(f"{r.ping_failures} of {r.pings} PINGs unanswered")
    if r.seq_restarts:
        f.append(f"the board restarted {r.seq_restarts} time(s)")
    if r.target_violations:
        f.append(f"{r.target_violations} targets outside the limits ({r.first_violation})")
    if r.limits is not None and r.targets_checked == 0:
        f.append("no JOINT_STATE in POSITION/TWIN to check targets against")
    if r.bad_config_accepted:
        f.append(f"{r.bad_config_accepted} CONFIG_SET outside the limits accepted")
    if r.intent_mismatches:
        f.append(f"{len(r.intent_mismatches)} items not classified as built")
    if r.expected:
        if r.exact:
            diff = [k for k in COUNTERS if r.expected[k] != r.observed[k]]
            if diff:
                f.append(
                    "STATS differ from the model: "
                    + ", ".join(f"{STATS_FIELDS[k]} board {r.observed[k]} model {r.expected[k]}" for k in diff)
                )
        else:
            bound = 2 * r.rx_lost
            diff = [k for k in COUNTERS if k != "bytes" and abs(r.expected[k] - r.observed[k]) > bound]
            if r.observed["bytes"] + r.rx_lost != r.expected["bytes"]:
                diff.append("bytes")
            if diff:
                f.append(f"STATS outside the bounds (rx_lost {r.rx_lost}): " + ", ".join(STATS_FIELDS[k] for k in diff))
