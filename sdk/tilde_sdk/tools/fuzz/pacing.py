"""How fast the fuzz bytes go out: two token buckets, by the board's clock and by the host's.

Each holds at most one burst: the bytes never come faster than the rate by the board's
clock, nor in a rush when a host catching up on a backlog of stream frames sees the board
clock jump. The host-clock bucket runs as much faster as the board ran faster than the
host's clock in the baseline (a simulator in fast or pumped lockstep mode)."""

from __future__ import annotations


def host_speed(baseline: list[tuple[float, float]]) -> float:
    """Board seconds per host second in the baseline's (board s, host s) frames, with 20 %
    to spare; at least 1."""
    if len(baseline) > 1 and baseline[-1][1] > baseline[0][1]:
        return max(1.0, 1.2 * (baseline[-1][0] - baseline[0][0]) / (baseline[-1][1] - baseline[0][1]))
    return 1.0


class Pacer:
    """`rate_bytes_s` in writes of at most `burst_bytes`; both buckets start empty at
    (now_b, now_w)."""

    def __init__(self, rate_bytes_s: float, burst_bytes: int, speed: float, now_b: float, now_w: float) -> None:
        self._rate = rate_bytes_s
        self._burst = float(burst_bytes)
        self._speed = speed
        self._allow_b = self._allow_w = 0.0
        self._last_b, self._last_w = now_b, now_w

    def refill(self, now_b: float, now_w: float) -> None:
        self._allow_b = min(self._burst, self._allow_b + self._rate * (now_b - self._last_b))
        self._allow_w = min(self._burst, self._allow_w + self._speed * self._rate * (now_w - self._last_w))
        self._last_b, self._last_w = now_b, now_w

    def allows(self, size: int) -> bool:
        return min(self._allow_b, self._allow_w) >= size

    def spend(self, size: int) -> None:
        self._allow_b -= size
        self._allow_w -= size
