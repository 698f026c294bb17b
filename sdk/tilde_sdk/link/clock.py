"""Maps MCU microseconds to host time, from PING/PONG exchanges.

Each exchange gives host send and receive times around one MCU timestamp. The
estimate is a least-squares line host = offset + rate * mcu over the exchanges with
the smallest round trips (the least queueing), so both the offset and the drift
of the MCU crystal are known. MCU time is a u32 in us and wraps every 71.6 min.
"""

from __future__ import annotations

from dataclasses import dataclass

_WRAP = 1 << 32


@dataclass(frozen=True)
class SyncSample:
    host_send: float  # s, host monotonic clock
    host_recv: float
    mcu_us: int  # unwrapped

    @property
    def rtt(self) -> float:
        return self.host_recv - self.host_send

    @property
    def host_mid(self) -> float:
        return 0.5 * (self.host_send + self.host_recv)


class ClockSync:
    def __init__(self, keep: int = 64, best_fraction: float = 0.5) -> None:
        if keep < 2 or not 0.0 < best_fraction <= 1.0:
            raise ValueError("keep must be >= 2 and best_fraction in (0, 1]")
        self._keep = keep
        self._best = best_fraction
        self._samples: list[SyncSample] = []
        self._last_raw: int | None = None
        self._wraps = 0
        self.offset = 0.0  # host seconds at mcu 0
        self.rate = 1e-6  # host seconds per mcu us
        self.valid = False

    def unwrap(self, mcu_us: int) -> int:
        if self._last_raw is not None and mcu_us < self._last_raw and self._last_raw - mcu_us > _WRAP // 2:
            self._wraps += 1
        self._last_raw = mcu_us
        return mcu_us + self._wraps * _WRAP

    def add(self, host_send: float, host_recv: float, mcu_us: int) -> None:
        self._samples.append(SyncSample(host_send, host_recv, self.unwrap(mcu_us)))
        del self._samples[: -self._keep]
        self._fit()

    def _fit(self) -> None:
        best = sorted(self._samples, key=lambda s: s.rtt)[: max(1, int(len(self._samples) * self._best))]
        if len(best) == 1:
            s = best[0]
            self.offset = s.host_mid - s.mcu_us * self.rate
            self.valid = True
            return
        n = len(best)
        mx = sum(s.mcu_us for s in best) / n
        my = sum(s.host_mid for s in best) / n
        sxx = sum((s.mcu_us - mx) ** 2 for s in best)
        if sxx > 0:
            self.rate = sum((s.mcu_us - mx) * (s.host_mid - my) for s in best) / sxx
        self.offset = my - self.rate * mx
        self.valid = True

    @property
    def drift_ppm(self) -> float:
        return (self.rate / 1e-6 - 1.0) * 1e6

    @property
    def best_rtt(self) -> float:
        return min((s.rtt for s in self._samples), default=float("nan"))

    def to_host(self, mcu_us: int) -> float:
        """Host monotonic time of an MCU timestamp (wrap-aware near the latest sample)."""
        if not self.valid:
            raise RuntimeError("no clock sync yet: call Device.sync_clock() first")
        full = mcu_us + self._wraps * _WRAP
        if self._last_raw is not None and mcu_us - self._last_raw > _WRAP // 2:
            full -= _WRAP
        return self.offset + self.rate * full
