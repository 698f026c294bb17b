"""What both boards counted on the twin UART over one window: the direct twin's health check
(direct.py measures it, errors.TwinLinkError carries it)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class TwinLinkReport:
    """What both boards counted on the twin UART over one window (deltas, except `*_total`)."""

    window_s: float  # DeltaHand board time
    tele_window_s: float  # TeleHand board time
    tele_tx_frames: int
    tele_tx_dropped: int
    rx_frames: int
    rx_bytes: int
    rx_rate_hz: float  # per DeltaHand second
    tele_tx_rate_hz: float  # per TeleHand second
    expected_hz: float  # the TeleHand's TWIN_HZ
    rx_lost: int
    errors: dict[str, int]  # decoder rejections by kind, over the window
    rx_frames_total: int
    errors_total: int

    @property
    def error_count(self) -> int:
        return sum(self.errors.values())

    @property
    def rate_fraction(self) -> float:
        return self.tele_tx_rate_hz / self.expected_hz if self.expected_hz > 0 else 0.0

    @property
    def delivered(self) -> float:
        """Share of the frames sent that the DeltaHand decoded (the windows' ends differ by
        a request's round trip, so a frame or two either way)."""
        return self.rx_frames / self.tele_tx_frames if self.tele_tx_frames else 0.0

    def __str__(self) -> str:
        errs = ", ".join(f"{k} {v}" for k, v in self.errors.items() if v) or "none"
        return (
            f"twin link over {self.window_s * 1000:.0f} ms: TeleHand sent {self.tele_tx_frames} frames "
            f"({self.tele_tx_rate_hz:.0f} Hz of TWIN_HZ {self.expected_hz:.0f}, {self.tele_tx_dropped} dropped), "
            f"DeltaHand decoded {self.rx_frames} ({self.rx_rate_hz:.0f} Hz), {self.rx_bytes} bytes, "
            f"lost {self.rx_lost} bytes, errors: {errs}"
        )
