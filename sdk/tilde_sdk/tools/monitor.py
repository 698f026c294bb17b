"""What a board is and what it is doing now, as plain data for a UI to render.

    info = read_info("/dev/ttyACM0")            # INFO without refusing a schema mismatch
    with connect("/dev/ttyACM0") as dev:        # a DeltaHand or TeleHand client
        for snap in Monitor(dev).watch(seconds=5):
            print(snap.streams, snap.joints, snap.faults)

Rates are measured over the interval between two snapshots (the first uses the mean
since the port was opened). Link errors are counted twice: by the host (sequence gaps,
frames its decoder rejected) and by the board (its STATS for the host port).
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from ..clients.deltahand import DeltaHand, FaultReport, WrongBoardError
from ..clients.telehand import TeleHand
from ..errors import DeviceTimeoutError, NackError
from ..link.device import Device
from ..link.discovery import resolve_board
from ..link.open_board import open_board
from ..protocol import check_info
from ..protocol import messages as m

STATUS_REASONS: dict[m.Status, str] = {
    m.Status.CALIBRATION_DEFAULTS: "stored calibration missing or corrupt; defaults are in use",
    m.Status.TWIN_ENABLED: "twin forwarding/following is on",
    m.Status.FAULT_LATCHED: "a fault is latched",
    m.Status.CONFIG_DIRTY: "configuration differs from the stored copy (not saved)",
}


# Answers to requests (the monitor's own STATS among them), not streams: left out of the rates.
RESPONSES = frozenset({"INFO", "PONG", "ACK", "NACK", "CONFIG_VALUE", "STATS"})


def _enum_name(kind: type[m.BoardKind] | type[m.Mode], value: int) -> str:
    try:
        return kind(value).name
    except ValueError:
        return f"unknown ({value})"


def _flag_names(kind: type[m.Capability] | type[m.Status], bits: int) -> tuple[str, ...]:
    names = [f.name or str(int(f)) for f in kind if bits & int(f)]
    extra = bits & ~sum(int(f) for f in kind)
    return (*names, f"0x{extra:X}") if extra else tuple(names)


@dataclass(frozen=True)
class BoardInfo:
    """A board's INFO, readable."""

    port: str
    kind: str
    firmware: str
    protocol_version: int
    schema_hash: int
    schema_match: bool
    mismatch: str  # why the SDK refuses this board, or ""
    uid: str
    capabilities: tuple[str, ...]
    status: tuple[str, ...]
    n_joints: int

    @classmethod
    def from_info(cls, port: str, info: m.Info) -> BoardInfo:
        try:
            check_info(info)
            mismatch = ""
        except ConnectionError as exc:
            mismatch = str(exc)
        return cls(
            port=port,
            kind=_enum_name(m.BoardKind, info.board_kind),
            firmware=f"{info.fw_major}.{info.fw_minor}.{info.fw_patch}",
            protocol_version=info.protocol_version,
            schema_hash=info.schema_hash,
            schema_match=not mismatch,
            mismatch=mismatch,
            uid=bytes(info.board_uid).hex(),
            capabilities=_flag_names(m.Capability, info.capabilities),
            status=_flag_names(m.Status, info.status),
            n_joints=info.n_joints,
        )


def read_info(spec: str, *, timeout: float = 0.5) -> BoardInfo:
    """HELLO -> INFO on the board `spec` names, reporting (not raising) a protocol mismatch."""
    with Device(resolve_board(spec).url, handshake=False, timeout=timeout) as dev:
        return BoardInfo.from_info(dev.port_name, dev.read_info())


def connect(spec: str, **kwargs: Any) -> DeltaHand | TeleHand:
    """The right client for the board `spec` names (a port, URL or discovery spec)."""
    board = resolve_board(spec)
    if board.kind == "telehand":
        return open_board(board, TeleHand, **kwargs)
    try:
        return open_board(board, DeltaHand, **kwargs)
    except WrongBoardError:
        return open_board(board, TeleHand, **kwargs)


@dataclass(frozen=True)
class StreamRate:
    name: str
    frames: int
    rate_hz: float  # over the last interval


@dataclass(frozen=True)
class LinkErrors:
    """Host side: sequence gaps and decoder rejections. Board side: None without STATS."""

    lost: int
    seq_restarts: int
    crc: int
    other_rejects: int
    board_rx_lost: int | None = None
    board_crc: int | None = None
    board_other_rejects: int | None = None
    board_tx_dropped: int | None = None


@dataclass(frozen=True)
class JointValue:
    joint: int
    value_mm: float  # DeltaHand: measured position; TeleHand: calibrated slider
    target_mm: float | None = None
    effort_permille: int | None = None


@dataclass(frozen=True)
class Snapshot:
    port: str
    board: str
    elapsed_s: float
    streams: tuple[StreamRate, ...]
    link: LinkErrors
    mode: str
    joints: tuple[JointValue, ...]
    faults: tuple[str, ...]  # readable, one per latched fault
    status: tuple[str, ...]  # readable status bits
    loop_hz: int | None


class Monitor:
    """Snapshots of one open board. Call `snapshot()` as often as you redraw."""

    def __init__(self, dev: Device, *, board_stats: bool = True) -> None:
        self.dev = dev
        self.board_stats = board_stats
        self._t0 = time.monotonic()
        self._prev: dict[str, tuple[int, float]] = {}

    def _rates(self, now: float) -> tuple[StreamRate, ...]:
        items = list(self.dev.link.streams.items())  # one C-level copy: the reader thread adds keys
        counts = {k: (s.frames, s.rate_hz) for k, s in items if k not in RESPONSES}
        out = []
        for name, (frames, mean_hz) in sorted(counts.items()):
            prev = self._prev.get(name)
            rate = mean_hz if prev is None or now <= prev[1] else (frames - prev[0]) / (now - prev[1])
            self._prev[name] = (frames, now)
            out.append(StreamRate(name, frames, rate))
        return tuple(out)

    def _stats(self) -> m.Stats | None:
        if not self.board_stats:
            return None
        try:
            return self.dev.stats(m.Port.HOST)
        except (DeviceTimeoutError, NackError):
            return None

    def _link(self, st: m.Stats | None) -> LinkErrors:
        c, link = self.dev.decoder.counters, self.dev.link
        other = c.errors - c.crc
        if st is None:
            return LinkErrors(link.lost, link.seq_restarts, c.crc, other)
        board_other = st.err_short + st.err_too_long + st.err_cobs + st.err_version + st.err_unknown_id + st.err_length
        return LinkErrors(
            link.lost, link.seq_restarts, c.crc, other, st.rx_lost, st.err_crc, board_other, st.tx_dropped
        )

    def _joints(self) -> tuple[str, tuple[JointValue, ...], tuple[str, ...], int]:
        js = self.dev.latest(m.JointState)
        if js is not None:
            joints = tuple(
                JointValue(j, js.position_um[j] / 1000, js.target_um[j] / 1000, js.effort[j]) for j in range(m.N_JOINTS)
            )
            if isinstance(self.dev, DeltaHand):
                faults = tuple(str(f) for f in self.dev.faults())
            else:
                codes = [c for c in m.FaultCode if c and js.fault_flags & (1 << int(c))]
                faults = tuple(str(FaultReport(c)) for c in codes)
            return _enum_name(m.Mode, js.mode), joints, faults, 0
        sl = self.dev.latest(m.Sliders)
        if sl is not None:
            joints = tuple(JointValue(j, sl.joint_um[j] / 1000) for j in range(m.N_JOINTS))
            mode = "TWIN" if sl.status & m.Status.TWIN_ENABLED else "IDLE"
            return mode, joints, (), sl.status
        return "-", (), (), 0

    def snapshot(self) -> Snapshot:
        now = time.monotonic()
        streams = self._rates(now)
        st = self._stats()
        mode, joints, faults, status = self._joints()
        status |= st.status if st is not None else 0
        info = self.dev.info
        return Snapshot(
            port=self.dev.port_name,
            board=_enum_name(m.BoardKind, info.board_kind) if info is not None else "-",
            elapsed_s=now - self._t0,
            streams=streams,
            link=self._link(st),
            mode=mode,
            joints=joints,
            faults=faults,
            status=tuple(f"{f.name}: {STATUS_REASONS[f]}" for f in STATUS_REASONS if status & f),
            loop_hz=st.loop_hz if st is not None else None,
        )

    def watch(self, seconds: float | None = None, period: float = 0.25) -> Iterator[Snapshot]:
        """A snapshot every `period` s, for `seconds` (None: until the caller stops)."""
        end = None if seconds is None else time.monotonic() + seconds
        while True:
            time.sleep(period if end is None else max(0.0, min(period, end - time.monotonic())))
            yield self.snapshot()
            if end is not None and time.monotonic() >= end:
                return
