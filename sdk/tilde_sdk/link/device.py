"""The device core shared by both boards' clients: one board on one port.

It is put together from the link's parts: the Connection (the port, its reader thread,
reconnect supervision), Subscriptions (where each decoded message goes: the waiting
request, the latest-state cache, callbacks, stream iterators), Requests (sequence
numbers, each reply matched by the request_seq it names, timeouts, retries, NACK BUSY
backoff) and LinkCounters (link_stats()). The handshake refuses a board built from
another protocol schema (ProtocolMismatchError), also one whose INFO has another layout.

Disconnects: when the port goes away (board unplugged, simulator killed) every
blocked request and stream iterator raises DisconnectedError at once, and so does
every call until the link is back. With `reconnect` (the default for ports named by
a path, URL or board spec) a supervisor thread reopens the same port (re-resolving a
spec such as serial:<SN> or virtual:deltahand, so a new tty number is found) every
20..250 ms and handshakes again; callbacks and subscriptions survive, `on_reconnect`
/ `on_disconnect` hooks are called, and `link_stats()` counts it all.
"""

from __future__ import annotations

import logging
import os
import random
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import fields
from typing import Self, TypeVar

import serial

from ..errors import DeviceTimeoutError, DisconnectedError, TildeError
from ..protocol import DecodeCounters, Message, ParamSpec, StreamDecoder, check_info, foreign_info
from ..protocol import messages as m
from .clock import ClockSync
from .config_copy import save_copy
from .connection import Connection, Port, WrongBoardError
from .requests import Requests
from .stats import LinkCounters, LinkSnapshot, LinkStats
from .subscriptions import Received, Subscriptions
from .transport import DEFAULT_BAUD

M = TypeVar("M", bound=Message)

log = logging.getLogger(__name__)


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
        self.timeout = timeout
        self.retries = retries
        self.busy_timeout = busy_timeout
        self.require_same_board = require_same_board
        self.decoder = StreamDecoder()
        self.clock = ClockSync()
        self.info: m.Info | None = None
        self._decode_lock = threading.Lock()
        self._counters = LinkCounters()
        self._subs = Subscriptions(lambda: self._counters.add("callback_errors"))
        # The reader thread starts here: everything it delivers to exists by now.
        self._conn = Connection(
            port,
            baudrate=baudrate,
            reconnect=reconnect,
            backoff=reconnect_backoff,
            counters=self._counters,
            on_data=self._on_data,
            on_down=self._subs.fail_all,
        )
        self._conn.handshake = self._reconnect_handshake
        self._requests = Requests(self._conn, self._subs, self._counters)
        if on_disconnect is not None:
            self._conn.on_disconnect(on_disconnect)
        if on_reconnect is not None:
            self._conn.on_reconnect(on_reconnect)
        if handshake:
            try:
                self.info = self.hello()
            except BaseException:
                self.close()
                raise

    # ---- lifecycle -------------------------------------------------------------
    @property
    def port_name(self) -> str:
        return self._conn.port_name

    @property
    def url(self) -> str:
        """The path or URL open now (a spec is resolved again on every reconnect)."""
        return self._conn.url

    @property
    def baudrate(self) -> int:
        return self._conn.baudrate

    @property
    def reconnect(self) -> bool:
        return self._conn.reconnect

    @property
    def link(self) -> LinkStats:
        """The live counters (link_stats() is a consistent copy)."""
        return self._counters.stats

    def close(self) -> None:
        self._conn.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def connected(self) -> bool:
        return self._conn.connected

    def wait_connected(self, timeout: float | None = None) -> bool:
        """Waits until the link is up (handshake done); False on timeout or when closed."""
        return self._conn.wait_up(timeout)

    def on_disconnect(self, callback: Callable[[DisconnectedError], None]) -> Callable[[], None]:
        """Calls `callback(error)` when the link goes down; returns an unsubscribe."""
        return self._conn.on_disconnect(callback)

    def on_reconnect(self, callback: Callable[[m.Info | None], None]) -> Callable[[], None]:
        """Calls `callback(info)` (the new INFO, or None without handshake) once the link
        is back; returns an unsubscribe."""
        return self._conn.on_reconnect(callback)

    def tap_tx(self, callback: Callable[[bytes], None]) -> Callable[[], None]:
        """Calls `callback(data)` with every byte string written to the board, in order, as
        it is written (the fuzz suite models the board's decoder from it); returns an
        unsubscribe."""
        return self._conn.tap_tx(callback)

    # ---- receive path ----------------------------------------------------------
    def _on_data(self, data: bytes, now: float) -> None:
        with self._decode_lock:
            packets = self.decoder.feed(data)
        with self._counters.lock:
            self._counters.stats.bytes += len(data)
        for pkt in packets:
            self._counters.count_frame(pkt, now)
            self._subs.deliver(Received(now, pkt.seq, pkt.message))

    def _reconnect_handshake(self, port: Port) -> m.Info | None:
        if self.info is None:
            return None  # opened without a handshake: none on reconnect either
        info = self._read_info(port)
        check_info(info)
        old = self.info
        if self.require_same_board and (old.board_kind != info.board_kind or old.board_uid != info.board_uid):
            raise WrongBoardError(
                f"another board answered on {port.url} (kind {info.board_kind}, uid {bytes(info.board_uid).hex()}; "
                f"was kind {old.board_kind}, uid {bytes(old.board_uid).hex()})"
            )
        self.info = info
        return info

    # ---- send path -------------------------------------------------------------
    def send(self, msg: Message, seq: int | None = None) -> int:
        """Sends one message without waiting; returns its sequence number."""
        return self._requests.send(msg, seq)

    def send_raw(self, data: bytes) -> None:
        """Writes bytes as they are (tests and the fuzz suite use it to send garbage)."""
        self._conn.write(self._conn.live(), bytes(data), 0)

    def request(
        self,
        msg: Message,
        reply: type[M],
        *,
        timeout: float | None = None,
        retries: int | None = None,
    ) -> M:
        """Sends `msg` and returns its answer: the `reply` (INFO, PONG, CONFIG_VALUE, STATS;
        m.Ack for a command) whose request_seq names it, never another request's, so several
        requests of one kind may be in flight. Raises NackError, DeviceTimeoutError or
        DisconnectedError. A NACK BUSY is retried for up to `busy_timeout` seconds."""
        return self._requests.request(
            msg,
            reply,
            timeout=self.timeout if timeout is None else timeout,
            retries=self.retries if retries is None else retries,
            busy_timeout=self.busy_timeout,
        )

    def command(self, msg: Message, *, timeout: float | None = None) -> None:
        """A request answered by ACK (or NACK)."""
        self.request(msg, m.Ack, timeout=timeout)

    # ---- statistics ------------------------------------------------------------
    def link_stats(self) -> LinkSnapshot:
        """A consistent copy of the link's statistics (see LinkSnapshot)."""
        with self._decode_lock:
            c = self.decoder.counters
            decode = DecodeCounters(**{f.name: getattr(c, f.name) for f in fields(c)})
        return self._counters.snapshot(self.port_name, self.url, self.connected, decode)

    # ---- common requests -------------------------------------------------------
    def hello(self) -> m.Info:
        """Handshake: INFO, checked against this SDK's protocol version and schema hash."""
        info = self.read_info()
        check_info(info)
        self.info = info
        return info

    def read_info(self) -> m.Info:
        """HELLO -> INFO, not checked: also the INFO of a board built from another schema."""
        return self._read_info(None)

    def _read_info(self, port: Port | None) -> m.Info:
        with self._decode_lock:
            self.decoder.take_rejected_info()  # one from before this HELLO says nothing
        try:
            return self._requests.request(
                m.Hello(m.PROTOCOL_VERSION, m.SCHEMA_HASH),
                m.Info,
                timeout=self.timeout,
                retries=self.retries,
                busy_timeout=self.busy_timeout,
                port=port,
            )
        except DeviceTimeoutError:
            # An INFO of another length (another schema) was rejected by the decoder: read
            # its hash from it, so the caller can refuse the board by name.
            with self._decode_lock:
                raw = self.decoder.take_rejected_info()
            other = foreign_info(raw) if raw is not None else None
            if other is None:
                raise
            return other

    def ping(self) -> tuple[float, m.Pong]:
        """One PING; returns the round trip in seconds and the PONG. Feeds clock sync."""
        token = random.getrandbits(32)
        t0 = time.monotonic()
        pong = self.request(m.Ping(token, int(t0 * 1e6)), m.Pong)
        t1 = time.monotonic()
        self.clock.add(t0, t1, pong.mcu_rx_us)
        return t1 - t0, pong

    def sync_clock(self, n: int = 16) -> ClockSync:
        for _ in range(n):
            self.ping()
        return self.clock

    def get_param(self, param: str | int, index: int = 0) -> int:
        spec = param_spec(param)
        return self.request(m.ConfigGet(spec.id, index), m.ConfigValue).value

    def set_param(self, param: str | int, value: int, index: int = 0) -> int:
        """Writes a parameter after checking it against the schema; returns the value in force."""
        spec = param_spec(param)
        if spec.read_only:
            raise ValueError(f"{spec.name} is read only")
        if not spec.min <= value <= spec.max:
            raise ValueError(f"{spec.name} = {value} outside [{spec.min}, {spec.max}] {spec.unit}".rstrip())
        if spec.per_joint and not 0 <= index < m.N_JOINTS:
            raise ValueError(f"{spec.name} index {index} outside 0..{m.N_JOINTS - 1}")
        return self.request(m.ConfigSet(spec.id, index, int(value)), m.ConfigValue).value

    def store_config(self, action: m.ConfigAction = m.ConfigAction.SAVE, *, keep_copy: bool = True) -> None:
        """CONFIG_STORE. After a SAVE, a host-side copy of the configuration is kept too
        (tilde_sdk.link.config_copy: an upload erases what the board stores), unless `keep_copy`
        is False or $TILDE_CONFIG_COPY is 0; a copy that cannot be written is logged, not raised."""
        self.command(m.ConfigStore(int(action)), timeout=max(self.timeout, 1.0))
        if action == m.ConfigAction.SAVE and keep_copy and os.environ.get("TILDE_CONFIG_COPY", "1") != "0":
            try:
                log.info("%s: configuration copy kept in %s", self.port_name, save_copy(self))
            except (OSError, TildeError) as e:
                log.warning("%s: no host copy of the configuration kept: %s", self.port_name, e)

    def set_mode(self, mode: m.Mode) -> None:
        self.command(m.SetMode(int(mode)))

    def stats(self, port: m.Port = m.Port.HOST) -> m.Stats:
        return self.request(m.StatsGet(int(port)), m.Stats)

    def clear_faults(self, mask: int = 0xFFFF) -> None:
        self.command(m.FaultClear(mask))

    # ---- streams ---------------------------------------------------------------
    def latest(self, kind: type[M]) -> M | None:
        rec = self._subs.latest(kind)
        return rec.message if rec is not None else None  # type: ignore[return-value]

    def latest_received(self, kind: type[Message]) -> Received | None:
        return self._subs.latest(kind)

    def subscribe(self, kind: type[Message], callback: Callable[[Received], None]) -> Callable[[], None]:
        """Calls `callback` (on the reader thread) for every `kind` message; returns an
        unsubscribe. Subscriptions survive reconnects; an exception in a callback is
        logged and counted (LinkSnapshot.callback_errors), never fatal to the link."""
        return self._subs.subscribe(kind, callback)

    def stream(self, kind: type[M], timeout: float = 1.0) -> Iterator[M]:
        """Iterates over `kind` messages as they arrive. Raises DisconnectedError when the
        link goes down (or the device is closed) and DeviceTimeoutError on `timeout` s of
        silence. After a reconnect, start a new iteration."""
        for rec in self.stream_received(kind, timeout):
            yield rec.message  # type: ignore[misc]

    def stream_received(self, kind: type[Message], timeout: float = 1.0) -> Iterator[Received]:
        return self._subs.stream(kind, timeout, self._conn.check_alive)

    def wait_for(self, kind: type[M], predicate: Callable[[M], bool] = lambda _: True, timeout: float = 1.0) -> M:
        return self._subs.wait_for(kind, predicate, timeout, self._conn.check_alive)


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
