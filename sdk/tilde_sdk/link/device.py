"""The device core shared by both boards' clients.

A background thread reads the port, decodes frames and dispatches them: to the
request waiting for that answer, to the latest-state cache, to callbacks and to
stream iterators. Requests carry a sequence number so ACK/NACK are matched to
them; they time out and retry, and a NACK BUSY ("try again later": the DeltaHand
says it to POSITION/TWIN for a few ms after boot) is retried with a bounded
backoff. The handshake refuses a board built from another protocol schema
(ProtocolMismatchError).

Disconnects: when the port goes away (board unplugged, simulator killed) every
blocked request and stream iterator raises DisconnectedError at once, and so does
every call until the link is back. With `reconnect` (the default for ports named by
a path, URL or board spec) a supervisor thread reopens the same port (re-resolving a
spec such as serial:<SN> or virtual:deltahand, so a new tty number is found) every
20..250 ms and handshakes again; callbacks and subscriptions survive, `on_reconnect`
/ `on_disconnect` hooks are called, and `link_stats()` counts it all.
"""

from __future__ import annotations

import contextlib
import logging
import os
import queue
import random
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, fields
from typing import Any, Self, TypeVar

import serial

from ..errors import DeviceTimeoutError, DisconnectedError, NackError, PortOpenError, TildeError, WriteTimeoutError
from ..protocol import (
    DecodeCounters,
    Message,
    Packet,
    ParamSpec,
    ProtocolMismatchError,
    StreamDecoder,
    check_info,
    encode,
)
from ..protocol import messages as m
from . import discovery
from .clock import ClockSync
from .transport import DEFAULT_BAUD, NodeIdentity, open_port, pty_identity, read_some, same_node

M = TypeVar("M", bound=Message)

log = logging.getLogger(__name__)

RATE_WINDOW_S = 1.0  # StreamStats.recent_rate_hz window
_MCU_WRAP = 1 << 32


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


@dataclass(frozen=True)
class Received:
    host_time: float
    seq: int
    message: Message


class _Waiter:
    def __init__(self, match: Callable[[Message], bool], req_id: int, seq: int) -> None:
        self.match = match
        self.req_id = req_id
        self.seq = seq
        self.event = threading.Event()
        self.result: Message | None = None
        self.error: DisconnectedError | None = None

    def offer(self, msg: Message) -> bool:
        answers = isinstance(msg, (m.Nack, m.Ack)) and msg.msg_id == self.req_id and msg.seq == self.seq
        if not answers and not self.match(msg):
            return False
        self.result = msg
        self.event.set()
        return True


class _Conn:
    """One open port and its reader thread."""

    def __init__(self, port: serial.SerialBase, url: str) -> None:
        self.port = port
        self.url = url
        self.dead = threading.Event()
        self.error: DisconnectedError | None = None
        self.thread: threading.Thread | None = None

    def shut(self, join_s: float) -> None:
        """Waits for the reader (unless called from it), then closes the port."""
        t = self.thread
        if t is not None and t is not threading.current_thread():
            t.join(timeout=join_s)
        with contextlib.suppress(OSError, serial.SerialException):
            self.port.close()


class _WrongBoard(TildeError):
    pass


_StreamItem = Received | DisconnectedError

_READ_ERRORS = (OSError, serial.SerialException, TypeError, AttributeError, ValueError)


class Device:
    """One board on one port. Use as a context manager.

    `port`: a path, a pyserial URL, a board spec (serial:<SN>, vid:pid, virtual:deltahand;
    see tilde_sdk.link.discovery) or an open pyserial port. `reconnect` defaults to True for
    names and False for port objects. `busy_timeout`: how long a request answered NACK
    BUSY is retried (with backoff from 2 ms to 50 ms) before NackError; 0 disables.
    `require_same_board`: refuse (stay disconnected) if another board (kind or uid)
    answers the reconnect handshake."""

    def __init__(
        self,
        port: str | serial.SerialBase,
        *,
        baudrate: int = DEFAULT_BAUD,
        timeout: float = 0.5,
        retries: int = 2,
        handshake: bool = True,
        reconnect: bool | None = None,
        busy_timeout: float = 1.0,
        require_same_board: bool = True,
        on_disconnect: Callable[[DisconnectedError], None] | None = None,
        on_reconnect: Callable[[m.Info | None], None] | None = None,
        reconnect_backoff: tuple[float, float] = (0.02, 0.25),
    ) -> None:
        self.port_name = port if isinstance(port, str) else str(port.port)
        self.baudrate = baudrate
        self.timeout = timeout
        self.retries = retries
        self.busy_timeout = busy_timeout
        self.require_same_board = require_same_board
        self.reconnect = isinstance(port, str) if reconnect is None else reconnect
        self._backoff = reconnect_backoff
        self.decoder = StreamDecoder()
        self.link = LinkStats()
        self.clock = ClockSync()
        self.info: m.Info | None = None
        self._seq = random.randrange(0x10000)
        self._lock = threading.Lock()  # waiters, callbacks, queues, stats
        self._tx_lock = threading.Lock()
        self._decode_lock = threading.Lock()
        self._state_lock = threading.RLock()  # the connection and up/down state
        self._waiters: list[_Waiter] = []
        self._latest: dict[type[Message], Received] = {}
        self._callbacks: dict[type[Message], list[Callable[[Received], None]]] = {}
        self._queues: list[tuple[type[Message], queue.Queue[_StreamItem]]] = []
        self._tx_taps: list[Callable[[bytes], None]] = []
        self._disconnect_hooks: list[Callable[[DisconnectedError], None]] = []
        self._reconnect_hooks: list[Callable[[m.Info | None], None]] = []
        if on_disconnect is not None:
            self._disconnect_hooks.append(on_disconnect)
        if on_reconnect is not None:
            self._reconnect_hooks.append(on_reconnect)
        self._last_seq: int | None = None
        self._closing = threading.Event()
        self._up_event = threading.Event()
        self._error: DisconnectedError | None = None
        self._down_since = 0.0
        self._supervisor: threading.Thread | None = None
        self._supervising = False  # a supervisor is at work (guarded by _state_lock)
        self._port_object = None if isinstance(port, str) else port
        self._pty: NodeIdentity | None = None
        self.url = self.port_name
        if isinstance(port, str):
            self._spec = port
            self._is_spec = discovery.is_spec(port)
            url = self._resolve()
            sport = open_port(url, baudrate)
            # A pty named directly never comes back once its simulator is gone; a spec or a
            # symlink may point at a new one.
            self._pty = None if self._is_spec else pty_identity(url)
        else:
            self._spec = self.port_name
            self._is_spec = False
            url = self.port_name
            sport = port
        self._conn: _Conn | None = None
        self._start_conn(sport, url)
        self._set_up()
        if handshake:
            try:
                self.info = self.hello()
            except BaseException:
                self.close()
                raise

    # ---- lifecycle -------------------------------------------------------------
    def close(self) -> None:
        self._closing.set()
        closed = DisconnectedError(f"{self.port_name}: closed")
        self._wake_all(closed)  # a reconnect handshake in flight gives up at once
        with self._state_lock:
            sup = self._supervisor
        if sup is not None and sup.ident is not None and sup is not threading.current_thread():
            sup.join(timeout=3.0)
        conn = self._conn
        if conn is not None:
            conn.shut(join_s=2.0)
        self._up_event.clear()
        self._wake_all(closed)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def connected(self) -> bool:
        return self._error is None and not self._closing.is_set()

    @property
    def _port(self) -> serial.SerialBase:
        """The port now open (changes across reconnects)."""
        conn = self._conn
        assert conn is not None
        return conn.port

    def wait_connected(self, timeout: float | None = None) -> bool:
        """Waits until the link is up (handshake done); False on timeout or when closed."""
        return self._up_event.wait(timeout) and not self._closing.is_set()

    def on_disconnect(self, callback: Callable[[DisconnectedError], None]) -> Callable[[], None]:
        """Calls `callback(error)` when the link goes down; returns an unsubscribe."""
        with self._lock:
            self._disconnect_hooks.append(callback)
        return lambda: self._remove(self._disconnect_hooks, callback)

    def on_reconnect(self, callback: Callable[[m.Info | None], None]) -> Callable[[], None]:
        """Calls `callback(info)` (the new INFO, or None without handshake) once the link
        is back; returns an unsubscribe."""
        with self._lock:
            self._reconnect_hooks.append(callback)
        return lambda: self._remove(self._reconnect_hooks, callback)

    def _remove(self, hooks: list[Any], callback: object) -> None:
        with self._lock, contextlib.suppress(ValueError):
            hooks.remove(callback)

    def tap_tx(self, callback: Callable[[bytes], None]) -> Callable[[], None]:
        """Calls `callback(data)` with every byte string written to the board, in order, as
        it is written (the fuzz suite models the board's decoder from it); returns an
        unsubscribe."""
        with self._tx_lock:
            self._tx_taps.append(callback)

        def untap() -> None:
            with self._tx_lock, contextlib.suppress(ValueError):
                self._tx_taps.remove(callback)

        return untap

    # ---- connection management -----------------------------------------------------
    def _resolve(self) -> str:
        return discovery.resolve(self._spec) if self._is_spec else self._spec

    def _start_conn(self, port: serial.SerialBase, url: str) -> _Conn:
        conn = _Conn(port, url)
        with self._state_lock:
            self._conn = conn
            self.url = url
        conn.thread = threading.Thread(
            target=self._read_loop, args=(conn,), name=f"tilde-reader {self.port_name}", daemon=True
        )
        conn.thread.start()
        return conn

    def _set_up(self) -> None:
        with self._state_lock:
            self._error = None
            self._last_seq = None
            with self._lock:
                self.link.connects += 1
            self._up_event.set()

    def _link_lost(self, conn: _Conn, exc: BaseException) -> None:
        with self._state_lock:
            if conn.dead.is_set():
                return
            tail = "; reconnecting in the background" if self.reconnect and not self._closing.is_set() else ""
            err = DisconnectedError(f"{self.port_name}: {exc}{tail}")
            conn.error = err
            conn.dead.set()
            current = conn is self._conn
            fire = current and self._up_event.is_set()
            if current:
                if self._error is None:
                    self._error = err
                self._up_event.clear()
            if fire:
                self._down_since = time.monotonic()
                with self._lock:
                    self.link.disconnects += 1
                    self.link.last_disconnect = str(exc)
            start = current and self.reconnect and not self._closing.is_set() and not self._supervising
            if start:
                self._supervising = True
                self._supervisor = threading.Thread(
                    target=self._supervise, name=f"tilde-reconnect {self.port_name}", daemon=True
                )
                self._supervisor.start()
        self._wake_all(err)
        if fire:
            with self._lock:
                hooks = list(self._disconnect_hooks)
            for h in hooks:
                self._call_hook(h, err)

    def _call_hook(self, hook: Callable[..., None], arg: object) -> None:
        try:
            hook(arg)
        except Exception:
            with self._lock:
                self.link.callback_errors += 1
            log.exception("tilde_sdk: a connection hook raised")

    def _reopen(self) -> tuple[serial.SerialBase, str]:
        if self._port_object is not None:
            p = self._port_object
            with contextlib.suppress(OSError, serial.SerialException):
                p.close()
            try:
                p.open()
            except (OSError, serial.SerialException) as exc:
                raise PortOpenError(self.port_name, exc) from exc
            return p, self.port_name
        url = self._resolve()
        if self._pty is not None and (url != self._pty.path or not same_node(self._pty)):
            raise PortOpenError(url, OSError(f"the pty {self._pty.path} is gone (a pty never comes back)"))
        return open_port(url, self.baudrate), url

    def _supervise(self) -> None:
        old = self._conn
        if old is not None:
            old.shut(join_s=1.0)
        lo, hi = self._backoff
        delay = lo
        while not self._closing.is_set():
            with self._lock:
                self.link.reconnect_attempts += 1
            try:
                port, url = self._reopen()
            except (TildeError, OSError, ValueError, serial.SerialException) as exc:
                log.debug("tilde_sdk: reconnect to %s: %s", self.port_name, exc)
                if self._closing.wait(delay):
                    return
                delay = min(delay * 1.5, hi)
                continue
            conn = self._start_conn(port, url)
            info: m.Info | None = None
            try:
                if self.info is not None:
                    info = self._handshake(conn)
            except (ProtocolMismatchError, _WrongBoard) as exc:
                self._give_up(conn, exc)
                return
            except (DeviceTimeoutError, DisconnectedError, NackError) as exc:
                log.debug("tilde_sdk: reconnect handshake on %s: %s", url, exc)
                self._drop(conn)
                if self._closing.wait(delay):
                    return
                delay = min(delay * 1.5, hi)
                continue
            with self._state_lock:
                if self._closing.is_set():
                    return
                if conn.dead.is_set():
                    continue
                down = time.monotonic() - self._down_since
                if info is not None:
                    self.info = info
                with self._lock:
                    self.link.reconnects += 1
                    self.link.last_downtime_s = down
                    self.link.total_downtime_s += down
                self._set_up()
                # From here a new loss starts a new supervisor (this one only calls hooks now).
                self._supervising = False
            with self._lock:
                hooks = list(self._reconnect_hooks)
            for h in hooks:
                self._call_hook(h, info)
            return

    def _drop(self, conn: _Conn) -> None:
        conn.dead.set()
        conn.shut(join_s=1.0)

    def _give_up(self, conn: _Conn, exc: BaseException) -> None:
        with self._state_lock:
            self._error = DisconnectedError(f"{self.port_name}: not reconnecting: {exc}")
            self._supervising = False
        self._drop(conn)
        log.warning("tilde_sdk: %s", self._error)

    def _handshake(self, conn: _Conn) -> m.Info:
        info = self._request(m.Hello(m.PROTOCOL_VERSION, m.SCHEMA_HASH), lambda x: isinstance(x, m.Info), conn=conn)
        assert isinstance(info, m.Info)
        check_info(info)
        old = self.info
        if (
            self.require_same_board
            and old is not None
            and (old.board_kind != info.board_kind or old.board_uid != info.board_uid)
        ):
            raise _WrongBoard(
                f"another board answered on {conn.url} (kind {info.board_kind}, uid {bytes(info.board_uid).hex()}; "
                f"was kind {old.board_kind}, uid {bytes(old.board_uid).hex()})"
            )
        return info

    # ---- receive path ----------------------------------------------------------
    def _read_loop(self, conn: _Conn) -> None:
        port = conn.port
        closing = self._closing
        dead = conn.dead
        while not closing.is_set() and not dead.is_set():
            try:
                data = read_some(port)
            except _READ_ERRORS as exc:
                if not closing.is_set():
                    self._link_lost(conn, exc)
                break
            if data:
                now = time.monotonic()
                with self._decode_lock:
                    packets = self.decoder.feed(data)
                with self._lock:
                    self.link.bytes += len(data)
                for pkt in packets:
                    self._dispatch(pkt, now)

    def _dispatch(self, pkt: Packet, now: float) -> None:
        msg = pkt.message
        rec = Received(now, pkt.seq, msg)
        with self._lock:
            link = self.link
            link.frames += 1
            gap = 0
            if self._last_seq is not None:
                gap = (pkt.seq - self._last_seq - 1) & 0xFFFF
                if gap > 0x1000:
                    link.seq_restarts += 1
                    gap = 0
                else:
                    link.lost += gap
            self._last_seq = pkt.seq
            st = link.streams.get(msg.NAME)
            if st is None:
                st = link.streams[msg.NAME] = StreamStats(first=now, window_start=now)
            st.frames += 1
            st.last = now
            st.lost += gap
            st.window_frames += 1
            if now - st.window_start >= RATE_WINDOW_S:
                st.recent_rate_hz = st.window_frames / (now - st.window_start)
                st.window_start = now
                st.window_frames = 0
            mcu = getattr(msg, "mcu_time_us", None)
            if isinstance(mcu, int):
                if st.mcu_last is not None:
                    d = (mcu - st.mcu_last) % _MCU_WRAP
                    if d < _MCU_WRAP // 2:  # else the board clock restarted (a reset)
                        st.mcu_span_us += d
                        st.mcu_intervals += 1
                st.mcu_last = mcu
            self._latest[type(msg)] = rec
            if self._waiters:
                self._waiters = [w for w in self._waiters if not w.offer(msg)]
            callbacks = tuple(self._callbacks.get(type(msg), ()))
            queues = [q for t, q in self._queues if t is type(msg)] if self._queues else ()
        for cb in callbacks:
            try:
                cb(rec)
            except Exception:
                with self._lock:
                    self.link.callback_errors += 1
                log.exception("tilde_sdk: a %s callback raised", msg.NAME)
        for q in queues:
            q.put(rec)

    def _wake_all(self, err: DisconnectedError) -> None:
        with self._lock:
            for w in self._waiters:
                w.error = err
                w.event.set()
            self._waiters.clear()
            for _, q in self._queues:
                q.put(err)

    # ---- send path -------------------------------------------------------------
    def _next_seq(self) -> int:
        with self._lock:
            self._seq = (self._seq + 1) & 0xFFFF
            return self._seq

    def _check_alive(self) -> None:
        if self._closing.is_set():
            raise DisconnectedError(f"{self.port_name}: closed")
        if self._error is not None:
            raise self._error

    def _live_conn(self) -> _Conn:
        with self._state_lock:
            self._check_alive()
            conn = self._conn
        assert conn is not None
        return conn

    def _write(self, conn: _Conn, data: bytes, frames: int) -> None:
        if conn.dead.is_set():
            raise conn.error or DisconnectedError(f"{self.port_name}: closed")
        try:
            with self._tx_lock:
                try:
                    conn.port.write(data)
                finally:
                    for tap in self._tx_taps:  # (a timed-out write may have sent part of it)
                        tap(data)
        except serial.SerialTimeoutException as exc:
            raise WriteTimeoutError(self.port_name, len(data), float(conn.port.write_timeout or 0.0)) from exc
        except (OSError, serial.SerialException) as exc:
            self._link_lost(conn, exc)
            raise conn.error or DisconnectedError(f"{self.port_name}: {exc}") from exc
        with self._lock:
            self.link.tx_frames += frames
            self.link.tx_bytes += len(data)

    def send(self, msg: Message, seq: int | None = None) -> int:
        """Sends one message without waiting; returns its sequence number."""
        conn = self._live_conn()
        s = self._next_seq() if seq is None else seq
        self._write(conn, encode(msg, s), 1)
        return s

    def send_raw(self, data: bytes) -> None:
        """Writes bytes as they are (tests and the fuzz suite use it to send garbage)."""
        self._write(self._live_conn(), bytes(data), 0)

    def request(
        self,
        msg: Message,
        match: Callable[[Message], bool],
        *,
        timeout: float | None = None,
        retries: int | None = None,
    ) -> Message:
        """Sends `msg` and returns the first answer `match` accepts, or its ACK.
        Raises NackError, DeviceTimeoutError or DisconnectedError. A NACK BUSY is
        retried for up to `busy_timeout` seconds."""
        return self._request(msg, match, timeout=timeout, retries=retries)

    def _request(
        self,
        msg: Message,
        match: Callable[[Message], bool],
        *,
        timeout: float | None = None,
        retries: int | None = None,
        conn: _Conn | None = None,
    ) -> Message:
        timeout = self.timeout if timeout is None else timeout
        retries = self.retries if retries is None else retries
        attempts = 0
        timeouts = 0
        busy_deadline: float | None = None
        busy_delay = 0.002
        while True:
            c = self._live_conn() if conn is None else conn
            seq = self._next_seq()
            w = _Waiter(match, msg.ID, seq)
            with self._lock:
                self._waiters.append(w)
            try:
                self._write(c, encode(msg, seq), 1)
            except BaseException:
                with self._lock:
                    if w in self._waiters:
                        self._waiters.remove(w)
                raise
            attempts += 1
            w.event.wait(timeout)
            with self._lock:
                if w in self._waiters:
                    self._waiters.remove(w)
            if w.result is not None:
                if not isinstance(w.result, m.Nack):
                    return w.result
                nack = w.result
                if nack.error == int(m.Error.BUSY) and self.busy_timeout > 0:
                    now = time.monotonic()
                    if busy_deadline is None:
                        busy_deadline = now + self.busy_timeout
                    if now + busy_delay <= busy_deadline:
                        with self._lock:
                            self.link.busy_retries += 1
                        if self._closing.wait(busy_delay):
                            raise DisconnectedError(f"{self.port_name}: closed")
                        busy_delay = min(busy_delay * 2, 0.05)
                        continue
                raise NackError(msg.NAME, nack.error, nack.detail, attempts)
            if w.error is not None:
                raise w.error
            if c.dead.is_set():
                raise c.error or DisconnectedError(f"{self.port_name}: closed")
            timeouts += 1
            if timeouts > retries:
                raise DeviceTimeoutError(msg.NAME, timeout, timeouts)
            with self._lock:
                self.link.request_retries += 1

    def command(self, msg: Message, *, timeout: float | None = None) -> None:
        """A request answered by ACK (or NACK)."""
        self.request(msg, lambda _: False, timeout=timeout)

    # ---- statistics ------------------------------------------------------------
    def link_stats(self) -> LinkSnapshot:
        """A consistent copy of the link's statistics (see LinkSnapshot)."""
        now = time.monotonic()
        with self._decode_lock:
            c = self.decoder.counters
            decode = DecodeCounters(**{f.name: getattr(c, f.name) for f in fields(c)})
        with self._lock:
            k = self.link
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
                port=self.port_name,
                url=self.url,
                connected=self.connected,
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

    # ---- common requests -------------------------------------------------------
    def hello(self) -> m.Info:
        """Handshake: INFO, checked against this SDK's protocol version and schema hash."""
        info = self.request(m.Hello(m.PROTOCOL_VERSION, m.SCHEMA_HASH), lambda x: isinstance(x, m.Info))
        assert isinstance(info, m.Info)
        check_info(info)
        self.info = info
        return info

    def ping(self) -> tuple[float, m.Pong]:
        """One PING; returns the round trip in seconds and the PONG. Feeds clock sync."""
        token = random.getrandbits(32)
        t0 = time.monotonic()
        pong = self.request(m.Ping(token, int(t0 * 1e6)), lambda x: isinstance(x, m.Pong) and x.token == token)
        t1 = time.monotonic()
        assert isinstance(pong, m.Pong)
        self.clock.add(t0, t1, pong.mcu_rx_us)
        return t1 - t0, pong

    def sync_clock(self, n: int = 16) -> ClockSync:
        for _ in range(n):
            self.ping()
        return self.clock

    def get_param(self, param: str | int, index: int = 0) -> int:
        spec = param_spec(param)
        v = self.request(
            m.ConfigGet(spec.id, index),
            lambda x: isinstance(x, m.ConfigValue) and x.param == spec.id and x.index == index,
        )
        assert isinstance(v, m.ConfigValue)
        return v.value

    def set_param(self, param: str | int, value: int, index: int = 0) -> int:
        """Writes a parameter after checking it against the schema; returns the value in force."""
        spec = param_spec(param)
        if spec.read_only:
            raise ValueError(f"{spec.name} is read only")
        if not spec.min <= value <= spec.max:
            raise ValueError(f"{spec.name} = {value} outside [{spec.min}, {spec.max}] {spec.unit}".rstrip())
        if spec.per_joint and not 0 <= index < m.N_JOINTS:
            raise ValueError(f"{spec.name} index {index} outside 0..{m.N_JOINTS - 1}")
        v = self.request(
            m.ConfigSet(spec.id, index, int(value)),
            lambda x: isinstance(x, m.ConfigValue) and x.param == spec.id and x.index == index,
        )
        assert isinstance(v, m.ConfigValue)
        return v.value

    def store_config(self, action: m.ConfigAction = m.ConfigAction.SAVE, *, keep_copy: bool = True) -> None:
        """CONFIG_STORE. After a SAVE, a host-side copy of the configuration is kept too
        (tilde_sdk.link.config_copy: an upload erases what the board stores), unless `keep_copy`
        is False or $TILDE_CONFIG_COPY is 0; a copy that cannot be written is logged, not raised."""
        self.command(m.ConfigStore(int(action)), timeout=max(self.timeout, 1.0))
        if action == m.ConfigAction.SAVE and keep_copy and os.environ.get("TILDE_CONFIG_COPY", "1") != "0":
            from .config_copy import save_copy

            try:
                log.info("%s: configuration copy kept in %s", self.port_name, save_copy(self))
            except (OSError, TildeError) as e:
                log.warning("%s: no host copy of the configuration kept: %s", self.port_name, e)

    def set_mode(self, mode: m.Mode) -> None:
        self.command(m.SetMode(int(mode)))

    def stats(self, port: m.Port = m.Port.HOST) -> m.Stats:
        s = self.request(m.StatsGet(int(port)), lambda x: isinstance(x, m.Stats) and x.port == int(port))
        assert isinstance(s, m.Stats)
        return s

    def clear_faults(self, mask: int = 0xFFFF) -> None:
        self.command(m.FaultClear(mask))

    # ---- streams ---------------------------------------------------------------
    def latest(self, kind: type[M]) -> M | None:
        with self._lock:
            rec = self._latest.get(kind)
        return rec.message if rec is not None else None  # type: ignore[return-value]

    def latest_received(self, kind: type[Message]) -> Received | None:
        with self._lock:
            return self._latest.get(kind)

    def subscribe(self, kind: type[Message], callback: Callable[[Received], None]) -> Callable[[], None]:
        """Calls `callback` (on the reader thread) for every `kind` message; returns an
        unsubscribe. Subscriptions survive reconnects; an exception in a callback is
        logged and counted (LinkSnapshot.callback_errors), never fatal to the link."""
        with self._lock:
            self._callbacks.setdefault(kind, []).append(callback)

        def unsubscribe() -> None:
            with self._lock, contextlib.suppress(ValueError):
                self._callbacks[kind].remove(callback)

        return unsubscribe

    def stream(self, kind: type[M], timeout: float = 1.0) -> Iterator[M]:
        """Iterates over `kind` messages as they arrive. Raises DisconnectedError when the
        link goes down (or the device is closed) and DeviceTimeoutError on `timeout` s of
        silence. After a reconnect, start a new iteration."""
        for rec in self.stream_received(kind, timeout):
            yield rec.message  # type: ignore[misc]

    def stream_received(self, kind: type[Message], timeout: float = 1.0) -> Iterator[Received]:
        q: queue.Queue[_StreamItem] = queue.Queue()
        entry = (kind, q)
        with self._lock:
            self._queues.append(entry)
        try:
            self._check_alive()
            while True:
                try:
                    rec = q.get(timeout=timeout)
                except queue.Empty:
                    self._check_alive()
                    raise DeviceTimeoutError(f"{kind.NAME} stream", timeout, 1) from None
                if isinstance(rec, DisconnectedError):
                    raise rec
                yield rec
        finally:
            with self._lock:
                self._queues.remove(entry)

    def wait_for(self, kind: type[M], predicate: Callable[[M], bool] = lambda _: True, timeout: float = 1.0) -> M:
        deadline = time.monotonic() + timeout
        for msg in self.stream(kind, timeout=timeout):
            if predicate(msg):
                return msg
            if time.monotonic() > deadline:
                break
        raise DeviceTimeoutError(f"{kind.NAME} matching condition", timeout, 1)


def param_spec(param: str | int) -> ParamSpec:
    """The schema's description of a parameter, by name or id."""
    if isinstance(param, str):
        try:
            pid = m.ParamId[param.upper()]
        except KeyError:
            raise ValueError(f"unknown parameter {param!r}; known: {', '.join(p.name for p in m.ParamId)}") from None
        return m.PARAMS[int(pid)]
    if param not in m.PARAMS:
        raise ValueError(f"unknown parameter id {param}")
    return m.PARAMS[param]
