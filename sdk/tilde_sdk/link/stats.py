"""What the host counts of one link: frames, bytes, gaps in the board's sequence numbers, rates
per stream (host and board clock), reconnects and retries; `LinkSnapshot` is one consistent copy."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

from ..protocol import DecodeCounters, Packet

RATE_WINDOW_S = 1.0  # StreamStats.recent_rate_hz window
_MCU_WRAP = 1 << 32
_SEQ_RESTART = 0x1000  # a jump this large is a board reset, not lost frames


@dataclass
class StreamStats:
    """Arrivals of one message type (mutable; updated by the reader thread)."""

    frames: int = 0
    first: float = 0.0
    last: float = 0.0
    lost: int = 0  # sequence numbers missing just before frames of this stream (see LinkSnapshot)
    recent_rate_hz: float = 0.0  # over the last complete window of RATE_WINDOW_S
    window_start: float = 0.0
    window_frames: int = 0
    mcu_intervals: int = 0  # board-clock intervals summed in mcu_span_us
    mcu_span_us: int = 0
    mcu_last: int | None = None

    @property
    def rate_hz(self) -> float:
        span = self.last - self.first
        return (self.frames - 1) / span if self.frames > 1 and span > 0 else 0.0

    @property
    def board_rate_hz(self) -> float:
        """Frames per second of the board's own clock (mcu_time_us), for messages that
        carry one: independent of host scheduling, and of lost frames only by their count."""
        return self.mcu_intervals / (self.mcu_span_us / 1e6) if self.mcu_span_us > 0 else 0.0

    def count(self, now: float, gap: int, mcu: object) -> None:
        self.frames += 1
        self.last = now
        self.lost += gap
        self.window_frames += 1
        if now - self.window_start >= RATE_WINDOW_S:
            self.recent_rate_hz = self.window_frames / (now - self.window_start)
            self.window_start = now
            self.window_frames = 0
        if isinstance(mcu, int):
            if self.mcu_last is not None:
                d = (mcu - self.mcu_last) % _MCU_WRAP
                if d < _MCU_WRAP // 2:  # else the board clock restarted (a reset)
                    self.mcu_span_us += d
                    self.mcu_intervals += 1
            self.mcu_last = mcu


@dataclass
class LinkStats:
    """What the host saw of one board's stream (mutable; `Device.link_stats()` copies it)."""

    frames: int = 0
    lost: int = 0  # gaps in the board's sequence numbers
    seq_restarts: int = 0  # jumps too large to be losses: the board reset
    streams: dict[str, StreamStats] = field(default_factory=dict)
    bytes: int = 0
    tx_frames: int = 0
    tx_bytes: int = 0
    connects: int = 0  # successful opens, the first included
    disconnects: int = 0
    reconnects: int = 0
    reconnect_attempts: int = 0
    last_disconnect: str = ""
    last_downtime_s: float = 0.0  # from the link lost to the handshake done again
    total_downtime_s: float = 0.0
    callback_errors: int = 0
    busy_retries: int = 0
    request_retries: int = 0  # requests sent again after a timeout


@dataclass(frozen=True)
class StreamSnapshot:
    """One stream, at one moment."""

    name: str
    frames: int
    rate_hz: float  # over the stream's whole life, host clock
    recent_rate_hz: float  # over the last complete ~1 s window, host clock
    board_rate_hz: float  # by the board's mcu_time_us (0 for messages without one)
    lost: int  # sequence numbers missing just before this stream's frames
    last_age_s: float  # since the last frame


@dataclass(frozen=True)
class LinkSnapshot:
    """Everything the host knows about one link, at one moment (`Device.link_stats()`).

    `decode` are the decoder's counters (bytes, frames, and one count per rejected
    segment by reason: short, too_long, cobs, crc, version, unknown_id, length), exact
    and cumulative over reconnects. A frame cut by a disconnect and the partial frame a
    new connection starts with are one rejected segment.

    `lost` counts gaps in the board's sequence numbers. The board numbers every frame
    it sends with one counter, so a gap is attributed to the stream of the frame after
    it (`streams[...].lost`): exact for a link that carries one stream, an estimate
    when replies and faults are interleaved."""

    port: str
    url: str
    connected: bool
    frames: int
    bytes: int
    lost: int
    seq_restarts: int
    decode: DecodeCounters
    tx_frames: int
    tx_bytes: int
    connects: int
    disconnects: int
    reconnects: int
    reconnect_attempts: int
    last_disconnect: str
    last_downtime_s: float
    total_downtime_s: float
    callback_errors: int
    busy_retries: int
    request_retries: int
    streams: dict[str, StreamSnapshot]

    @property
    def decode_errors(self) -> int:
        return self.decode.errors

    def render(self) -> str:
        state = "connected" if self.connected else "DISCONNECTED"
        last = f"; last: {self.last_disconnect}" if self.last_disconnect else ""
        d = self.decode
        lines = [
            f"{self.port} ({self.url}): {state}; {self.frames} frames, {self.bytes} bytes in; "
            f"{self.tx_frames} frames, {self.tx_bytes} bytes out",
            f"  lost by sequence number {self.lost}, board restarts {self.seq_restarts}; "
            f"decode errors {d.errors} (crc {d.crc}, cobs {d.cobs}, short {d.short}, too_long {d.too_long}, "
            f"version {d.version}, unknown_id {d.unknown_id}, length {d.length})",
            f"  connects {self.connects}, disconnects {self.disconnects}, reconnects {self.reconnects} "
            f"(last downtime {self.last_downtime_s:.3f} s){last}",
        ]
        for s in sorted(self.streams.values(), key=lambda s: -s.frames):
            board = f", {s.board_rate_hz:.1f} Hz board clock" if s.board_rate_hz else ""
            lines.append(
                f"  {s.name:<13} {s.frames:>8} frames  {s.recent_rate_hz:8.1f} Hz now, "
                f"{s.rate_hz:.1f} Hz overall{board}, lost {s.lost}"
            )
        return "\n".join(lines)


class LinkCounters:
    """The link's LinkStats behind a lock, and the accounting of each frame that arrives."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.stats = LinkStats()
        self._last_seq: int | None = None

    def restart_seq(self) -> None:
        """A new connection: the next frame's sequence number starts afresh."""
        with self.lock:
            self._last_seq = None

    def add(self, name: str, n: int = 1) -> None:
        with self.lock:
            setattr(self.stats, name, getattr(self.stats, name) + n)

    def count_frame(self, pkt: Packet, now: float) -> None:
        msg = pkt.message
        with self.lock:
            link = self.stats
            link.frames += 1
            gap = 0
            if self._last_seq is not None:
                gap = (pkt.seq - self._last_seq - 1) & 0xFFFF
                if gap > _SEQ_RESTART:
                    link.seq_restarts += 1
                    gap = 0
                else:
                    link.lost += gap
            self._last_seq = pkt.seq
            st = link.streams.get(msg.NAME)
            if st is None:
                st = link.streams[msg.NAME] = StreamStats(first=now, window_start=now)
            st.count(now, gap, getattr(msg, "mcu_time_us", None))

    def snapshot(self, port: str, url: str, connected: bool, decode: DecodeCounters) -> LinkSnapshot:
        now = time.monotonic()
        with self.lock:
            k = self.stats
            streams = {
                name: StreamSnapshot(
                    name,
                    s.frames,
                    s.rate_hz,
                    s.recent_rate_hz if s.recent_rate_hz else s.rate_hz,
                    s.board_rate_hz,
                    s.lost,
                    now - s.last,
                )
                for name, s in k.streams.items()
            }
            return LinkSnapshot(
                port=port,
                url=url,
                connected=connected,
                frames=k.frames,
                bytes=k.bytes,
                lost=k.lost,
                seq_restarts=k.seq_restarts,
                decode=decode,
                tx_frames=k.tx_frames,
                tx_bytes=k.tx_bytes,
                connects=k.connects,
                disconnects=k.disconnects,
                reconnects=k.reconnects,
                reconnect_attempts=k.reconnect_attempts,
                last_disconnect=k.last_disconnect,
                last_downtime_s=k.last_downtime_s,
                total_downtime_s=k.total_downtime_s,
                callback_errors=k.callback_errors,
                busy_retries=k.busy_retries,
                request_retries=k.request_retries,
                streams=streams,
            )
