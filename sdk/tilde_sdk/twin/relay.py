"""Host-relayed twin, for boards not wired to each other: every SLIDERS frame from the
TeleHand is forwarded to the DeltaHand as SET_TARGETS on the TeleHand's reader thread
(no queue, no extra thread: the lowest latency the host allows).

Safety rests on the DeltaHand, not on this process: while relaying, its watchdog is
set short and to stop the motors, so a dead relay (crashed host, unplugged TeleHand)
stops the hand within `watchdog_ms`. Settings changed here are restored by stop().
"""

from __future__ import annotations

import contextlib
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from ..clients.deltahand import DeltaHand
from ..clients.telehand import TeleHand
from ..errors import TildeError
from ..link.subscriptions import Received
from ..protocol import messages as m
from .errors import RelayError

SWITCH_INTERVAL_S = 0.0005


@dataclass(frozen=True)
class Forwarded:
    """One relayed frame: what was sent and where it came from."""

    targets_um: tuple[int, ...]
    host_time: float  # host monotonic s when the write returned
    seq: int  # of the SET_TARGETS frame sent to the DeltaHand
    source_mcu_us: int  # the SLIDERS scan it came from, TeleHand clock
    source_host_time: float  # when that SLIDERS frame arrived
    source_seq: int  # that SLIDERS frame's sequence number


@dataclass(frozen=True)
class RelayStats:
    """The relay so far. Latency is host-receive (the read that brought the frame) to
    write-done; `board_rate_hz` counts forwarded frames per second of TeleHand time."""

    received: int
    forwarded: int
    dropped: int  # received but not forwarded (a write failed)
    stale: int  # forwarded later than stale_ms after receipt
    upstream_lost: int  # SLIDERS frames lost on the TeleHand link (sequence gaps)
    clipped: int  # frames with a joint clipped to the DeltaHand's limits
    duration_s: float  # host time, first to last forward
    board_span_s: float  # TeleHand time (mcu_time_us) of the same frames
    rate_hz: float  # forwarded per host second
    board_rate_hz: float  # forwarded per TeleHand second
    latency_p50_ms: float
    latency_p99_ms: float
    latency_max_ms: float
    last_forward_age_s: float
    error: str | None

    def __str__(self) -> str:
        return (
            f"relay: {self.forwarded} forwarded of {self.received} in {self.duration_s:.2f} s "
            f"({self.rate_hz:.0f} Hz host, {self.board_rate_hz:.0f} Hz board), latency p50 "
            f"{self.latency_p50_ms:.3f} ms p99 {self.latency_p99_ms:.3f} ms max {self.latency_max_ms:.3f} ms, "
            f"dropped {self.dropped}, stale {self.stale}, lost upstream {self.upstream_lost}, "
            f"clipped {self.clipped}" + (f", last error: {self.error}" if self.error else "")
        )


def _percentile(sorted_ms: list[float], q: float) -> float:
    if not sorted_ms:
        return 0.0
    return sorted_ms[min(len(sorted_ms) - 1, int(q * (len(sorted_ms) - 1) + 0.5))]


class Relay:
    """TeleHand SLIDERS -> DeltaHand SET_TARGETS from the host. start() / stop(), or `with`."""

    mode = "relay"

    def __init__(
        self,
        tele: TeleHand,
        hand: DeltaHand,
        *,
        rate_hz: int = 1000,
        min_rate_hz: int = 500,
        watchdog_ms: int = 100,
        stale_ms: float = 20.0,
        latency_window: int = 8192,
        on_forward: Callable[[Forwarded], object] | None = None,
    ) -> None:
        """`on_forward(Forwarded)` runs after each SET_TARGETS is written (on the TeleHand's
        reader thread), e.g. to log the action in a recording: keep it short."""
        if rate_hz < min_rate_hz:
            raise ValueError(f"rate_hz {rate_hz} is below min_rate_hz {min_rate_hz}")
        self.tele = tele
        self.hand = hand
        self.rate_hz = rate_hz
        self.min_rate_hz = min_rate_hz
        self.watchdog_ms = watchdog_ms
        self.stale_s = stale_ms / 1000.0
        self.on_forward = on_forward
        self._switch_interval: float | None = None
        self._lat: deque[float] = deque(maxlen=latency_window)
        self._lock = threading.Lock()
        self._restore: list[tuple[TeleHand | DeltaHand, str, int]] = []
        self._unsubscribe: list[Callable[[], None]] = []
        self._running = False
        self._configured = False
        self._lo: tuple[int, ...] = ()
        self._hi: tuple[int, ...] = ()
        self._reset_counters()

    def _reset_counters(self) -> None:
        self._received = self._forwarded = self._dropped = self._stale = self._clipped = 0
        self._t_first = self._t_last = 0.0
        self._mcu_first = self._mcu_last = 0
        self._lost0 = self.tele.link.lost
        self._error: str | None = None
        self._lat.clear()

    # ---- setup -------------------------------------------------------------------------
    def _set(self, dev: TeleHand | DeltaHand, name: str, value: int) -> None:
        old = dev.get_param(name)
        if old != value:
            dev.set_param(name, value)
            self._restore.append((dev, name, old))

    def configure(self) -> None:
        """Stream rate, DeltaHand watchdog and limits; idempotent. Raises RelayError."""
        if self._configured:
            return
        try:
            # The twin forward would cap SLIDERS at SLIDERS_TWIN_HZ and is useless unwired.
            self._set(self.tele, "TWIN_ENABLE", 0)
            rate = min(self.rate_hz, self.tele.get_param("SCAN_HZ"))
            if rate < self.min_rate_hz:
                raise RelayError(f"the TeleHand scans at {rate} Hz, under the relay's {self.min_rate_hz} Hz")
            if self.tele.get_param("SLIDERS_HZ") < rate:
                self._set(self.tele, "SLIDERS_HZ", rate)
            self._set(self.hand, "WATCHDOG_MS", self.watchdog_ms)
            self._set(self.hand, "WATCHDOG_ACTION", 1)  # stop the motors, not hold
        except TildeError:
            self._undo()
            raise
        lim = self.hand.limits(refresh=True)
        self._lo = tuple(round(v * 1000) for v in lim.min_mm)
        self._hi = tuple(round(v * 1000) for v in lim.max_mm)
        self._configured = True

    def _undo(self) -> None:
        self._configured = False
        while self._restore:
            dev, name, old = self._restore.pop()
            with contextlib.suppress(TildeError):
                dev.set_param(name, old)

    # ---- running -----------------------------------------------------------------------
    def start(self) -> None:
        """Configures (if not yet) and starts forwarding. The DeltaHand must be in POSITION
        mode to act on the targets; use engage() for a start without a jump."""
        if self._running:
            return
        self.configure()
        with self._lock:
            self._reset_counters()
            self._running = True
        # The forward runs on the TeleHand's reader thread, which must get the GIL within a
        # fraction of a ms; CPython's default switch interval (5 ms) would let another
        # thread (the DeltaHand's reader, a recorder) hold it that long.
        self._switch_interval = sys.getswitchinterval()
        sys.setswitchinterval(min(self._switch_interval, SWITCH_INTERVAL_S))
        self._unsubscribe = [self.tele.subscribe(m.Sliders, self._on_sliders)]

    def _on_sliders(self, rec: Received) -> None:
        msg = rec.message
        assert isinstance(msg, m.Sliders)
        with self._lock:
            if not self._running:
                return
            self._received += 1
            lims = zip(msg.joint_um, self._lo, self._hi, strict=True)
            um = tuple(lo if v < lo else hi if v > hi else v for v, lo, hi in lims)
            try:
                seq = self.hand.send(m.SetTargets(um))
            except TildeError as exc:
                self._dropped += 1
                self._error = str(exc)
                return
            done = time.monotonic()
            lat = done - rec.host_time
            self._lat.append(lat)
            if lat > self.stale_s:
                self._stale += 1
            if um != msg.joint_um:
                self._clipped += 1
            if self._forwarded == 0:
                self._t_first, self._mcu_first = done, msg.mcu_time_us
            self._forwarded += 1
            self._t_last, self._mcu_last = done, msg.mcu_time_us
        if self.on_forward is not None:
            self.on_forward(Forwarded(um, done, seq, msg.mcu_time_us, rec.host_time, rec.seq))

    @property
    def running(self) -> bool:
        return self._running

    def stats(self) -> RelayStats:
        with self._lock:  # copy only: the reader thread waits on this lock
            raw = list(self._lat)
            n, span = self._forwarded, self._t_last - self._t_first
            board_span = ((self._mcu_last - self._mcu_first) & 0xFFFFFFFF) / 1e6
            counts = (self._received, self._dropped, self._stale, self._clipped, self._t_last, self._error)
        received, dropped, stale, clipped, t_last, error = counts
        lat = sorted(x * 1000.0 for x in raw)
        return RelayStats(
            received=received,
            forwarded=n,
            dropped=dropped,
            stale=stale,
            upstream_lost=self.tele.link.lost - self._lost0,
            clipped=clipped,
            duration_s=span,
            board_span_s=board_span,
            rate_hz=(n - 1) / span if n > 1 and span > 0 else 0.0,
            board_rate_hz=(n - 1) / board_span if n > 1 and board_span > 0 else 0.0,
            latency_p50_ms=_percentile(lat, 0.50),
            latency_p99_ms=_percentile(lat, 0.99),
            latency_max_ms=lat[-1] if lat else 0.0,
            last_forward_age_s=time.monotonic() - t_last if n else float("inf"),
            error=error,
        )

    def stop(self, *, idle: bool = False) -> RelayStats:
        """Stops forwarding (no SET_TARGETS is written after this returns), restores the
        settings changed by configure(), and with `idle` switches the DeltaHand off."""
        with self._lock:
            self._running = False
        for unsub in self._unsubscribe:
            with contextlib.suppress(ValueError):
                unsub()
        self._unsubscribe = []
        if self._switch_interval is not None:
            sys.setswitchinterval(self._switch_interval)
            self._switch_interval = None
        st = self.stats()
        if idle:
            with contextlib.suppress(TildeError):
                self.hand.idle()
        self._undo()
        return st

    def __enter__(self) -> Relay:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
