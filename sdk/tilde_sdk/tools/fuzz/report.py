"""What one run measured, and how it prints: FuzzReport."""

from __future__ import annotations

from dataclasses import dataclass, field

from .kinds import EXPECT
from .model import COUNTERS, STATS_FIELDS


@dataclass
class FuzzReport:
    """What happened in one run_fuzz (the package doc says what must hold)."""

    board: str
    port: str
    seed: int
    seconds: float  # board seconds fuzzed
    wall_s: float
    stream: str
    items: int = 0
    items_by_kind: dict[str, int] = field(default_factory=dict)
    fuzz_bytes: int = 0
    skipped_unsafe: int = 0
    targets_sent: int = 0
    pings: int = 0
    ping_failures: int = 0
    ping_p50_ms: float = 0.0
    ping_max_ms: float = 0.0
    rate_before_hz: float = 0.0
    rate_during_hz: float = 0.0
    wall_rate_before_hz: float = 0.0
    wall_rate_during_hz: float = 0.0
    frames_before: int = 0
    frames_during: int = 0
    lost_during: int = 0
    seq_restarts: int = 0
    limits: list[tuple[int, int]] | None = None
    targets_checked: int = 0
    target_violations: int = 0
    first_violation: str = ""
    bad_config_accepted: int = 0
    nacks: int = 0
    faults: list[str] = field(default_factory=list)
    expected: dict[str, int] = field(default_factory=dict)  # model deltas
    observed: dict[str, int] = field(default_factory=dict)  # board STATS deltas
    rx_lost: int = 0
    tx_dropped: int = 0
    exact: bool = True  # counters compared exactly (rx_lost == 0) or within bounds
    outcomes_by_kind: dict[str, dict[str, int]] = field(default_factory=dict)
    intent_mismatches: list[str] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.failures

    def render(self) -> str:
        lines = [
            f"fuzz {self.board} on {self.port}: seed {self.seed}, "
            f"{self.seconds:.1f} board s in {self.wall_s:.1f} s wall",
            f"  sent {self.items} items ({self.fuzz_bytes} bytes), {self.pings} PINGs, {self.targets_sent} valid "
            f"SET_TARGETS; {self.skipped_unsafe} items withheld as unsafe",
            "  items: " + ", ".join(f"{k} {v}" for k, v in sorted(self.items_by_kind.items())),
            f"  {self.stream}: {self.rate_before_hz:.1f} Hz before, {self.rate_during_hz:.1f} Hz during "
            f"(board clock; host clock {self.wall_rate_before_hz:.1f} / {self.wall_rate_during_hz:.1f} Hz), "
            f"{self.lost_during} lost, {self.seq_restarts} board restarts",
            f"  PING: {self.pings - self.ping_failures}/{self.pings} answered, p50 {self.ping_p50_ms:.2f} ms, "
            f"max {self.ping_max_ms:.2f} ms",
        ]
        if self.limits is not None:
            lines.append(
                f"  targets: {self.targets_checked} JOINT_STATE checked against TARGET_MIN/MAX_UM, "
                f"{self.target_violations} outside"
                + (f" (first: {self.first_violation})" if self.first_violation else "")
            )
        lines.append(f"  CONFIG_SET outside the limits accepted: {self.bad_config_accepted}; NACKs {self.nacks}")
        if self.faults:
            lines.append(f"  faults: {'; '.join(self.faults[:5])}" + (" ..." if len(self.faults) > 5 else ""))
        how = "exact" if self.exact else f"within 2 x rx_lost = {2 * self.rx_lost}"
        lines.append(f"  host-port STATS vs the model ({how}; rx_lost {self.rx_lost}, tx_dropped {self.tx_dropped}):")
        lines.append(f"    {'counter':<12}{'model':>10}{'board':>10}")
        for k in COUNTERS:
            e, o = self.expected.get(k, 0), self.observed.get(k, 0)
            mark = "" if e == o else "  <-"
            lines.append(f"    {STATS_FIELDS[k]:<14}{e:>8}{o:>10}{mark}")
        lines.append("  outcomes by item kind (model):")
        for kind in sorted(self.outcomes_by_kind):
            oc = self.outcomes_by_kind[kind]
            want = EXPECT.get(kind)
            lines.append(
                f"    {kind:<21} "
                + ", ".join(f"{k} {v}" for k, v in sorted(oc.items()))
                + (f"  (must be {want})" if want else "")
            )
        if self.intent_mismatches:
            lines.append("  generator self-check failed: " + "; ".join(self.intent_mismatches[:5]))
        lines.append("  PASS" if self.ok else "  FAIL: " + "; ".join(self.failures))
        return "\n".join(lines)
