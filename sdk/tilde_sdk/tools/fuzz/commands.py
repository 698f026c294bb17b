"""The valid commands a run sends: PINGs, the SET_TARGETS that keep a DeltaHand's watchdog
quiet, and the STATS_GET brackets."""

from __future__ import annotations

import math

from ...errors import DeviceTimeoutError
from ...link.device import Device
from ...protocol import messages as m
from .report import FuzzReport


class ValidCommands:
    """PING every `ping_every_s` and, given `limits` (a DeltaHand in POSITION), SET_TARGETS
    every `targets_every_s`, by the board's clock, interleaved with the fuzz."""

    def __init__(
        self,
        device: Device,
        report: FuzzReport,
        limits: list[tuple[int, int]] | None,
        ping_every_s: float,
        targets_every_s: float,
    ) -> None:
        self._device = device
        self._report = report
        self._limits = limits
        self._ping_every_s = ping_every_s
        self._targets_every_s = targets_every_s
        self._next_targets = 0.0
        self._next_ping = 0.0
        self.rtts: list[float] = []  # s, of the PINGs answered

    def due(self, now_b: float) -> None:
        """Sends whichever command is due at board time `now_b`."""
        if self._limits is not None and now_b >= self._next_targets:
            # A slow sine around the middle of each joint's range: well inside the limits.
            phase_t = 2 * math.pi * 0.5 * now_b
            tg = tuple(
                int((lo + hi) / 2 + 0.3 * (hi - lo) * math.sin(phase_t + j)) for j, (lo, hi) in enumerate(self._limits)
            )
            self._device.send(m.SetTargets(tg))
            self._report.targets_sent += 1
            self._next_targets = now_b + self._targets_every_s
        if now_b >= self._next_ping:
            self.ping()
            self._next_ping = now_b + self._ping_every_s

    def ping(self) -> None:
        """One PING, counted in the report (answered or not)."""
        self._report.pings += 1
        try:
            rtt, _ = self._device.ping()
            self.rtts.append(rtt)
        except DeviceTimeoutError:
            self._report.ping_failures += 1


def stats_once(dev: Device, timeout: float) -> m.Stats:
    """The host port's STATS, asked for once: the model needs each STATS_GET written once,
    never retried."""
    return dev.request(m.StatsGet(int(m.Port.HOST)), m.Stats, timeout=timeout, retries=0)
