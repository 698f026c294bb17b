"""Requests: send with a fresh sequence number, wait for the answer (the reply of the type
asked for, or ACK/NACK, that names the request's seq), time out and retry, and retry a NACK
BUSY ("try again later": the DeltaHand says it to POSITION/TWIN for a few ms after boot) with
a bounded backoff."""

from __future__ import annotations

import random
import threading
import time
from typing import TypeVar

from ..errors import DeviceTimeoutError, DisconnectedError, NackError
from ..protocol import Message, encode
from ..protocol import messages as m
from .connection import Connection, Port
from .stats import LinkCounters
from .subscriptions import REPLIES, Pending, Subscriptions

R = TypeVar("R", bound=Message)

# What a request may wait for; a NACK always answers (and raises).
_ANSWERS = REPLIES - {m.Nack}

BUSY_FIRST_S = 0.002
BUSY_MOST_S = 0.05


class Requests:
    """The sending side of one Device: sequence numbers, requests and their retries."""

    def __init__(self, conn: Connection, subs: Subscriptions, counters: LinkCounters) -> None:
        self._conn = conn
        self._subs = subs
        self._counters = counters
        self._seq_lock = threading.Lock()
        self._seq = random.randrange(0x10000)

    def next_seq(self) -> int:
        with self._seq_lock:
            self._seq = (self._seq + 1) & 0xFFFF
            return self._seq

    def send(self, msg: Message, seq: int | None = None) -> int:
        conn = self._conn.live()
        s = self.next_seq() if seq is None else seq
        self._conn.write(conn, encode(msg, s), 1)
        return s

    def request(
        self,
        msg: Message,
        reply: type[R],
        *,
        timeout: float,
        retries: int,
        busy_timeout: float,
        port: Port | None = None,
    ) -> R:
        """The `reply` (a reply type, m.Ack for a command) that names this request; NackError,
        DeviceTimeoutError or DisconnectedError otherwise. `port`: a port not yet up (the
        reconnect handshake)."""
        if reply not in _ANSWERS:
            raise TypeError(f"{reply!r} answers no request; one of {', '.join(sorted(c.NAME for c in _ANSWERS))}")
        seqs: tuple[int, ...] = ()
        attempts = 0
        timeouts = 0
        busy_deadline: float | None = None
        busy_delay = BUSY_FIRST_S
        while True:
            w, c = self._send_one(msg, reply, seqs, port)
            seqs = w.seqs
            attempts += 1
            w.event.wait(timeout)
            self._subs.forget(w)
            if isinstance(w.result, reply):
                return w.result
            if w.result is not None:
                nack = w.result
                assert isinstance(nack, m.Nack)
                if nack.error == int(m.Error.BUSY) and busy_timeout > 0:
                    now = time.monotonic()
                    if busy_deadline is None:
                        busy_deadline = now + busy_timeout
                    if now + busy_delay <= busy_deadline:
                        self._counters.add("busy_retries")
                        if self._conn.closing.wait(busy_delay):
                            raise DisconnectedError(f"{self._conn.port_name}: closed")
                        busy_delay = min(busy_delay * 2, BUSY_MOST_S)
                        continue
                raise NackError(msg.NAME, nack.error, nack.detail, attempts)
            if w.error is not None:
                raise w.error
            if c.dead.is_set():
                raise c.error or DisconnectedError(f"{self._conn.port_name}: closed")
            timeouts += 1
            if timeouts > retries:
                raise DeviceTimeoutError(msg.NAME, timeout, timeouts)
            self._counters.add("request_retries")

    def _send_one(
        self, msg: Message, reply: type[Message], seqs: tuple[int, ...], port: Port | None
    ) -> tuple[Pending, Port]:
        c = self._conn.live() if port is None else port
        seq = self.next_seq()
        w = Pending(reply, msg.ID, (*seqs, seq))
        self._subs.expect(w)
        try:
            self._conn.write(c, encode(msg, seq), 1)
        except BaseException:
            self._subs.forget(w)
            raise
        return w, c
