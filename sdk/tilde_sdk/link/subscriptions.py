"""Where each decoded message goes: the request waiting for it, the latest of its type, the
callbacks subscribed to it and the stream iterators reading it. Apart from the requests that
send (requests.py) and the connection that reads (connection.py), as moteus keeps its queues."""

from __future__ import annotations

import contextlib
import logging
import queue
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TypeVar

from ..errors import DeviceTimeoutError, DisconnectedError
from ..protocol import Message
from ..protocol import messages as m

M = TypeVar("M", bound=Message)

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Received:
    host_time: float
    seq: int
    message: Message


# Every reply names its request's seq in request_seq (ACK and NACK its id too, in request_id).
REPLIES = frozenset(c for c in m.MESSAGES.values() if any(f.name == "request_seq" for f in c.FIELDS))


class Pending:
    """A request waiting for its answer: a reply of the type it expects (`reply`: ACK for a
    command) or a NACK, whose request_seq is one of `seqs` (the seqs of its tries: a late
    answer to an earlier try answers it too) and, for ACK and NACK, whose request_id is its
    id. Never by content: two requests of one kind may be in flight."""

    def __init__(self, reply: type[Message], req_id: int, seqs: tuple[int, ...]) -> None:
        self.reply = reply
        self.req_id = req_id
        self.seqs = seqs
        self.event = threading.Event()
        self.result: Message | None = None
        self.error: DisconnectedError | None = None

    def offer(self, msg: Message) -> bool:
        kind = type(msg)
        if kind is not self.reply and kind is not m.Nack:
            return False
        if getattr(msg, "request_seq", None) not in self.seqs:
            return False
        if isinstance(msg, (m.Ack, m.Nack)) and msg.request_id != self.req_id:
            return False
        self.result = msg
        self.event.set()
        return True


_StreamItem = Received | DisconnectedError


class Subscriptions:
    """Delivers every message to its takers (reader thread) and keeps them across reconnects.
    `on_callback_error` counts a callback that raised (it is logged, never fatal to the link)."""

    def __init__(self, on_callback_error: Callable[[], None]) -> None:
        self._lock = threading.Lock()
        self._latest: dict[type[Message], Received] = {}
        self._callbacks: dict[type[Message], list[Callable[[Received], None]]] = {}
        self._queues: list[tuple[type[Message], queue.Queue[_StreamItem]]] = []
        self._pending: list[Pending] = []
        self._on_callback_error = on_callback_error

    def deliver(self, rec: Received) -> None:
        msg = rec.message
        with self._lock:
            self._latest[type(msg)] = rec
            if self._pending:
                self._pending = [w for w in self._pending if not w.offer(msg)]
            callbacks = tuple(self._callbacks.get(type(msg), ()))
            queues = [q for t, q in self._queues if t is type(msg)] if self._queues else ()
        for cb in callbacks:
            try:
                cb(rec)
            except Exception:
                self._on_callback_error()
                log.exception("tilde_sdk: a %s callback raised", msg.NAME)
        for q in queues:
            q.put(rec)

    def fail_all(self, err: DisconnectedError) -> None:
        """The link went down: every waiting request and stream iterator raises `err`."""
        with self._lock:
            for w in self._pending:
                w.error = err
                w.event.set()
            self._pending.clear()
            for _, q in self._queues:
                q.put(err)

    # ---- requests --------------------------------------------------------------
    def expect(self, w: Pending) -> None:
        with self._lock:
            self._pending.append(w)

    def forget(self, w: Pending) -> None:
        with self._lock, contextlib.suppress(ValueError):
            self._pending.remove(w)

    # ---- latest, callbacks, streams -------------------------------------------
    def latest(self, kind: type[Message]) -> Received | None:
        with self._lock:
            return self._latest.get(kind)

    def subscribe(self, kind: type[Message], callback: Callable[[Received], None]) -> Callable[[], None]:
        with self._lock:
            self._callbacks.setdefault(kind, []).append(callback)

        def unsubscribe() -> None:
            with self._lock, contextlib.suppress(ValueError):
                self._callbacks[kind].remove(callback)

        return unsubscribe

    def stream(self, kind: type[Message], timeout: float, check_alive: Callable[[], None]) -> Iterator[Received]:
        """`kind` messages as they arrive; DisconnectedError when the link goes down (check_alive
        raises it when it already is), DeviceTimeoutError after `timeout` s of silence."""
        q: queue.Queue[_StreamItem] = queue.Queue()
        entry = (kind, q)
        with self._lock:
            self._queues.append(entry)
        try:
            check_alive()
            while True:
                try:
                    rec = q.get(timeout=timeout)
                except queue.Empty:
                    check_alive()
                    raise DeviceTimeoutError(f"{kind.NAME} stream", timeout, 1) from None
                if isinstance(rec, DisconnectedError):
                    raise rec
                yield rec
        finally:
            with self._lock:
                self._queues.remove(entry)

    def wait_for(
        self, kind: type[M], predicate: Callable[[M], bool], timeout: float, check_alive: Callable[[], None]
    ) -> M:
        deadline = time.monotonic() + timeout
        for rec in self.stream(kind, timeout, check_alive):
            msg: M = rec.message  # type: ignore[assignment]
            if predicate(msg):
                return msg
            if time.monotonic() > deadline:
                break
        raise DeviceTimeoutError(f"{kind.NAME} matching condition", timeout, 1)
