"""The device core shared by both boards' clients.

A background thread reads the port, decodes frames and dispatches them: to the
request waiting for that answer, to the latest-state cache, to callbacks and to
stream iterators. Requests carry a sequence number so ACK/NACK are matched to
them; they time out and retry. The handshake refuses a board built from another
protocol schema (ProtocolMismatchError).
"""

from __future__ import annotations

import contextlib
import queue
import random
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import TypeVar

import serial

from .clock import ClockSync
from .errors import DeviceTimeoutError, DisconnectedError, NackError
from .protocol import Message, Packet, ParamSpec, StreamDecoder, check_info, encode
from .protocol import messages as m
from .transport import DEFAULT_BAUD, open_port

M = TypeVar("M", bound=Message)


@dataclass
class StreamStats:
    """Arrivals of one message type."""

    frames: int = 0
    first: float = 0.0
    last: float = 0.0

    @property
    def rate_hz(self) -> float:
        span = self.last - self.first
        return (self.frames - 1) / span if self.frames > 1 and span > 0 else 0.0


@dataclass
class LinkStats:
    """What the host saw of one board's stream."""

    frames: int = 0
    lost: int = 0  # gaps in the board's sequence numbers
    seq_restarts: int = 0  # jumps too large to be losses: the board reset
    streams: dict[str, StreamStats] = field(default_factory=dict)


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

    def offer(self, msg: Message) -> bool:
        answers = isinstance(msg, (m.Nack, m.Ack)) and msg.msg_id == self.req_id and msg.seq == self.seq
        if not answers and not self.match(msg):
            return False
        self.result = msg
        self.event.set()
        return True


class Device:
    """One board on one port. Use as a context manager."""

    def __init__(
        self,
        port: str | serial.SerialBase,
        *,
        baudrate: int = DEFAULT_BAUD,
        timeout: float = 0.5,
        retries: int = 2,
        handshake: bool = True,
    ) -> None:
        self.port_name = port if isinstance(port, str) else str(port.port)
        self._port = open_port(port, baudrate) if isinstance(port, str) else port
        self.timeout = timeout
        self.retries = retries
        self.decoder = StreamDecoder()
        self.link = LinkStats()
        self.clock = ClockSync()
        self.info: m.Info | None = None
        self._seq = random.randrange(0x10000)
        self._lock = threading.Lock()
        self._tx_lock = threading.Lock()
        self._waiters: list[_Waiter] = []
        self._latest: dict[type[Message], Received] = {}
        self._callbacks: dict[type[Message], list[Callable[[Received], None]]] = {}
        self._queues: list[tuple[type[Message], queue.Queue[Received | None]]] = []
        self._last_seq: int | None = None
        self._closing = threading.Event()
        self._error: DisconnectedError | None = None
        self._thread = threading.Thread(target=self._read_loop, name=f"tilde-reader {self.port_name}", daemon=True)
        self._thread.start()
        if handshake:
            self.info = self.hello()

    # ---- lifecycle -------------------------------------------------------------
    def close(self) -> None:
        self._closing.set()
        self._thread.join(timeout=2.0)
        with contextlib.suppress(OSError, serial.SerialException):
            self._port.close()
        self._wake_all()

    def __enter__(self) -> Device:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def connected(self) -> bool:
        return self._error is None and not self._closing.is_set()

    # ---- receive path ----------------------------------------------------------
    def _read_loop(self) -> None:
        port = self._port
        while not self._closing.is_set():
            try:
                data = port.read(max(1, port.in_waiting))
            except (OSError, serial.SerialException, TypeError, AttributeError) as exc:
                if not self._closing.is_set():
                    self._error = DisconnectedError(f"{self.port_name}: {exc}")
                break
            if data:
                now = time.monotonic()
                for pkt in self.decoder.feed(data):
                    self._dispatch(pkt, now)
        self._wake_all()

    def _dispatch(self, pkt: Packet, now: float) -> None:
        msg = pkt.message
        rec = Received(now, pkt.seq, msg)
        with self._lock:
            link = self.link
            link.frames += 1
            if self._last_seq is not None:
                gap = (pkt.seq - self._last_seq - 1) & 0xFFFF
                if gap > 0x1000:
                    link.seq_restarts += 1
                else:
                    link.lost += gap
            self._last_seq = pkt.seq
            st = link.streams.get(msg.NAME)
            if st is None:
                st = link.streams[msg.NAME] = StreamStats(first=now)
            st.frames += 1
            st.last = now
            self._latest[type(msg)] = rec
            self._waiters = [w for w in self._waiters if not w.offer(msg)]
            callbacks = list(self._callbacks.get(type(msg), ()))
            queues = [q for t, q in self._queues if t is type(msg)]
        for cb in callbacks:
            cb(rec)
        for q in queues:
            q.put(rec)

    def _wake_all(self) -> None:
        with self._lock:
            for w in self._waiters:
                w.event.set()
            self._waiters.clear()
            for _, q in self._queues:
                q.put(None)

    # ---- send path -------------------------------------------------------------
    def _next_seq(self) -> int:
        with self._lock:
            self._seq = (self._seq + 1) & 0xFFFF
            return self._seq

    def _check_alive(self) -> None:
        if self._error is not None:
            raise self._error
        if self._closing.is_set():
            raise DisconnectedError(f"{self.port_name}: closed")

    def send(self, msg: Message, seq: int | None = None) -> int:
        """Sends one message without waiting; returns its sequence number."""
        self._check_alive()
        s = self._next_seq() if seq is None else seq
        frame = encode(msg, s)
        try:
            with self._tx_lock:
                self._port.write(frame)
        except (OSError, serial.SerialException) as exc:
            self._error = DisconnectedError(f"{self.port_name}: {exc}")
            raise self._error from exc
        return s

    def send_raw(self, data: bytes) -> None:
        """Writes bytes as they are (tests and the fuzz suite use it to send garbage)."""
        self._check_alive()
        with self._tx_lock:
            self._port.write(data)

    def request(
        self,
        msg: Message,
        match: Callable[[Message], bool],
        *,
        timeout: float | None = None,
        retries: int | None = None,
    ) -> Message:
        """Sends `msg` and returns the first answer `match` accepts, or its ACK.
        Raises NackError, DeviceTimeoutError or DisconnectedError."""
        timeout = self.timeout if timeout is None else timeout
        retries = self.retries if retries is None else retries
        for _ in range(retries + 1):
            seq = self._next_seq()
            w = _Waiter(match, msg.ID, seq)
            with self._lock:
                self._waiters.append(w)
            self.send(msg, seq)
            if w.event.wait(timeout) and w.result is not None:
                if isinstance(w.result, m.Nack):
                    raise NackError(msg.NAME, w.result.error, w.result.detail)
                return w.result
            with self._lock:
                if w in self._waiters:
                    self._waiters.remove(w)
            self._check_alive()
        raise DeviceTimeoutError(msg.NAME, timeout, retries + 1)

    def command(self, msg: Message, *, timeout: float | None = None) -> None:
        """A request answered by ACK (or NACK)."""
        self.request(msg, lambda _: False, timeout=timeout)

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

    def store_config(self, action: m.ConfigAction = m.ConfigAction.SAVE) -> None:
        self.command(m.ConfigStore(int(action)), timeout=max(self.timeout, 1.0))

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
        """Calls `callback` (on the reader thread) for every `kind` message; returns an unsubscribe."""
        with self._lock:
            self._callbacks.setdefault(kind, []).append(callback)

        def unsubscribe() -> None:
            with self._lock:
                self._callbacks[kind].remove(callback)

        return unsubscribe

    def stream(self, kind: type[M], timeout: float = 1.0) -> Iterator[M]:
        """Iterates over `kind` messages as they arrive; stops on disconnect, raises on silence."""
        for rec in self.stream_received(kind, timeout):
            yield rec.message  # type: ignore[misc]

    def stream_received(self, kind: type[Message], timeout: float = 1.0) -> Iterator[Received]:
        q: queue.Queue[Received | None] = queue.Queue()
        entry = (kind, q)
        with self._lock:
            self._queues.append(entry)
        try:
            while True:
                try:
                    rec = q.get(timeout=timeout)
                except queue.Empty:
                    raise DeviceTimeoutError(f"{kind.NAME} stream", timeout, 1) from None
                if rec is None:
                    self._check_alive()
                    return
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
