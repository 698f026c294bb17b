"""Direct twin: the TeleHand's UART1 drives the DeltaHand's Serial1, no PC in the loop.

The link is checked from both ends' STATS on Port.TWIN over one window: the TeleHand
must send at about TWIN_HZ by its own clock (uptime_us), and the DeltaHand must decode
about as many frames as were sent, with no errors or lost bytes. Counts and board
clocks, not host time, so a loaded host (or simulators slowed by it) does not skew it.
The check works in any DeltaHand mode (its twin decoder counts frames it then ignores),
so engage verifies the link before anything moves.
"""

from __future__ import annotations

import time

from ..clients.deltahand import DeltaHand
from ..clients.telehand import TeleHand
from ..protocol import messages as m
from .errors import TwinLinkError
from .link_report import TwinLinkReport

_ERR_FIELDS = ("err_short", "err_too_long", "err_cobs", "err_crc", "err_version", "err_unknown_id", "err_length")


def _errors(s: m.Stats) -> dict[str, int]:
    return {k: int(getattr(s, k)) for k in _ERR_FIELDS}


def measure_link(tele: TeleHand, hand: DeltaHand, window_s: float = 0.25) -> TwinLinkReport:
    """Counts the twin link's traffic over `window_s`; judges nothing."""
    h0, t0 = hand.stats(m.Port.TWIN), tele.stats(m.Port.TWIN)
    time.sleep(window_s)
    h1, t1 = hand.stats(m.Port.TWIN), tele.stats(m.Port.TWIN)
    span_s = ((h1.uptime_us - h0.uptime_us) & 0xFFFFFFFF) / 1e6
    tele_s = ((t1.uptime_us - t0.uptime_us) & 0xFFFFFFFF) / 1e6
    rx, tx = h1.rx_frames - h0.rx_frames, t1.tx_frames - t0.tx_frames
    e0, e1 = _errors(h0), _errors(h1)
    return TwinLinkReport(
        window_s=span_s,
        tele_window_s=tele_s,
        tele_tx_frames=tx,
        tele_tx_dropped=t1.tx_dropped - t0.tx_dropped,
        rx_frames=rx,
        rx_bytes=h1.rx_bytes - h0.rx_bytes,
        rx_rate_hz=rx / span_s if span_s > 0 else 0.0,
        tele_tx_rate_hz=tx / tele_s if tele_s > 0 else 0.0,
        expected_hz=float(tele.get_param("TWIN_HZ")),
        rx_lost=h1.rx_lost - h0.rx_lost,
        errors={k: e1[k] - e0[k] for k in _ERR_FIELDS},
        rx_frames_total=h1.rx_frames,
        errors_total=sum(e1.values()),
    )


def check_link(report: TwinLinkReport, min_rate_fraction: float = 0.5, min_delivered: float = 0.5) -> TwinLinkReport:
    """Raises TwinLinkError naming what failed; returns the report when the link is healthy.
    `min_delivered` is loose: a UART delivers all or corrupts (counted as errors), but
    simulators on a loaded host hold tens of ms of frames in their ptys."""
    r = report
    if r.tele_tx_frames == 0:
        why = "the TeleHand sent no frame on its twin UART (TWIN_ENABLE is off, or its firmware is not forwarding)"
    elif r.rx_frames == 0 and r.rx_bytes == 0:
        why = (
            f"the DeltaHand received nothing on its twin port (Serial1) while the TeleHand sent "
            f"{r.tele_tx_frames} frames: the boards are not wired to each other (TeleHand TX1 -> DeltaHand RX, "
            "common ground), or the DeltaHand listens on another port; use the host relay instead"
        )
    elif r.rx_frames == 0:
        why = (
            f"the DeltaHand received {r.rx_bytes} bytes but no valid frame: wrong baud rate or a noisy line "
            f"({r.error_count} decode errors)"
        )
    elif r.error_count or r.rx_lost:
        why = f"the link corrupts or loses data ({r.error_count} decode errors, {r.rx_lost} bytes lost)"
    elif r.rate_fraction < min_rate_fraction:
        why = (
            f"the TeleHand forwards at {r.tele_tx_rate_hz:.0f} Hz, under {min_rate_fraction:.0%} of "
            f"TWIN_HZ {r.expected_hz:.0f} (a busy TeleHand: lower SLIDERS_TWIN_HZ)"
        )
    elif r.rx_frames < min_delivered * r.tele_tx_frames - 3 and r.rx_rate_hz < min_delivered * r.tele_tx_rate_hz:
        # Short by both counts and rates (each per its own board's clock). Either alone misleads
        # on a loaded host: a simulator that stalls holds frames in its pty (counts fall behind)
        # or runs its clock slow (rates fall), yet loses nothing.
        why = (
            f"the DeltaHand decoded only {r.rx_frames} of the {r.tele_tx_frames} frames the TeleHand sent "
            f"({r.rx_rate_hz:.0f} of {r.tele_tx_rate_hz:.0f} frames/s)"
        )
    else:
        return r
    raise TwinLinkError(f"twin link check failed: {why}. Measured: {r}", r)


class DirectTwin:
    """The boards wired for twin: start() enables forwarding, checks the link, enters TWIN mode."""

    mode = "direct"

    def __init__(
        self, tele: TeleHand, hand: DeltaHand, *, window_s: float = 0.25, min_rate_fraction: float = 0.5
    ) -> None:
        self.tele = tele
        self.hand = hand
        self.window_s = window_s
        self.min_rate_fraction = min_rate_fraction
        self.report: TwinLinkReport | None = None
        self._checked_at = 0.0

    def prepare(self, reuse_s: float = 0.0) -> TwinLinkReport:
        """TeleHand forwarding on, then the link check (skipped when the last one passed less
        than `reuse_s` ago); the DeltaHand's mode is not touched."""
        if self.report is not None and time.monotonic() - self._checked_at < reuse_s:
            return self.report
        if not self.tele.twin_enabled():
            self.tele.set_twin(True)
        return self.verify_link()

    def verify_link(self, window_s: float | None = None) -> TwinLinkReport:
        """Measures the link now; raises TwinLinkError when it is dead or unhealthy."""
        rep = measure_link(self.tele, self.hand, self.window_s if window_s is None else window_s)
        self.report = None
        self.report = check_link(rep, self.min_rate_fraction)
        self._checked_at = time.monotonic()
        return self.report

    def follow(self) -> None:
        """DeltaHand to TWIN mode: it carries on from its commanded targets toward the TeleHand's."""
        self.hand.twin_mode()

    def start(self) -> TwinLinkReport:
        rep = self.prepare()
        self.follow()
        return rep

    def stop(self, *, idle: bool = False) -> None:
        """The DeltaHand holds where it is (POSITION) or goes IDLE; the TeleHand stops forwarding."""
        if idle:
            self.hand.idle()
        else:
            self.hand.position_mode(hold=True)
        self.tele.set_twin(False)
