"""One board's port over time: opening it (a path, URL or spec re-resolved on every reopen),
the reader thread, writes, and when the port goes away the supervision that reopens it and
handshakes again, with hooks for the moments it goes down and comes back."""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections.abc import Callable
from typing import Any

import serial

from ..errors import DeviceTimeoutError, DisconnectedError, NackError, PortOpenError, TildeError, WriteTimeoutError
from ..protocol import ProtocolMismatchError
from ..protocol import messages as m
from . import discovery
from .stats import LinkCounters
from .transport import NodeIdentity, open_port, pty_identity, read_some, same_node

log = logging.getLogger(__name__)

_READ_ERRORS = (OSError, serial.SerialException, TypeError, AttributeError, ValueError)


class WrongBoardError(TildeError):
    """Another board (kind or uid) answered the reconnect handshake."""


class Port:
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


# What the connection calls back into its device with.
OnData = Callable[[bytes, float], None]  # bytes read, host time (reader thread)
Handshake = Callable[[Port], "m.Info | None"]  # on a reopened port; None: the device does none
OnDown = Callable[[DisconnectedError], None]


class Connection:
    """The port of one Device; `reconnect` reopens it in the background when it is lost."""

    def __init__(
        self,
        port: str | serial.SerialBase,
        *,
        baudrate: int,
        reconnect: bool | None,
        backoff: tuple[float, float],
        counters: LinkCounters,
        on_data: OnData,
        on_down: OnDown,
    ) -> None:
        self.port_name = port if isinstance(port, str) else str(port.port)
        self.baudrate = baudrate
        self.reconnect = isinstance(port, str) if reconnect is None else reconnect
        self._backoff = backoff
        self._counters = counters
        self._on_data = on_data
        self._on_down = on_down
        self.handshake: Handshake = lambda _port: None  # the Device sets its own
        self.url = self.port_name
        self.state_lock = threading.RLock()  # the port and up/down state
        self._hook_lock = threading.Lock()
        self._tx_lock = threading.Lock()
        self._tx_taps: list[Callable[[bytes], None]] = []
        self._disconnect_hooks: list[Callable[[DisconnectedError], None]] = []
        self._reconnect_hooks: list[Callable[[m.Info | None], None]] = []
        self.closing = threading.Event()
        self._up = threading.Event()
        self.error: DisconnectedError | None = None
        self._down_since = 0.0
        self._supervisor: threading.Thread | None = None
        self._supervising = False  # a supervisor is at work (guarded by state_lock)
        self._port_object = None if isinstance(port, str) else port
        self._pty: NodeIdentity | None = None
        self.current: Port | None = None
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
        self._start(sport, url)
        self._set_up()

    # ---- state -----------------------------------------------------------------
    @property
    def connected(self) -> bool:
        return self.error is None and not self.closing.is_set()

    def wait_up(self, timeout: float | None) -> bool:
        return self._up.wait(timeout) and not self.closing.is_set()

    def check_alive(self) -> None:
        if self.closing.is_set():
            raise DisconnectedError(f"{self.port_name}: closed")
        if self.error is not None:
            raise self.error

    def live(self) -> Port:
        with self.state_lock:
            self.check_alive()
            conn = self.current
        assert conn is not None
        return conn

    def close(self) -> None:
        self.closing.set()
        closed = DisconnectedError(f"{self.port_name}: closed")
        self._on_down(closed)  # a reconnect handshake in flight gives up at once
        with self.state_lock:
            sup = self._supervisor
        if sup is not None and sup.ident is not None and sup is not threading.current_thread():
            sup.join(timeout=3.0)
        conn = self.current
        if conn is not None:
            conn.shut(join_s=2.0)
        self._up.clear()
        self._on_down(closed)

    # ---- hooks -----------------------------------------------------------------
    def on_disconnect(self, callback: Callable[[DisconnectedError], None]) -> Callable[[], None]:
        with self._hook_lock:
            self._disconnect_hooks.append(callback)
        return lambda: self._remove(self._disconnect_hooks, callback)

    def on_reconnect(self, callback: Callable[[m.Info | None], None]) -> Callable[[], None]:
        with self._hook_lock:
            self._reconnect_hooks.append(callback)
        return lambda: self._remove(self._reconnect_hooks, callback)

    def _remove(self, hooks: list[Any], callback: object) -> None:
        with self._hook_lock, contextlib.suppress(ValueError):
            hooks.remove(callback)

    def _call_hooks(self, hooks: list[Any], arg: object) -> None:
        with self._hook_lock:
            todo = list(hooks)
        for hook in todo:
            try:
                hook(arg)
            except Exception:
                self._counters.add("callback_errors")
                log.exception("tilde_sdk: a connection hook raised")

    def tap_tx(self, callback: Callable[[bytes], None]) -> Callable[[], None]:
        with self._tx_lock:
            self._tx_taps.append(callback)

        def untap() -> None:
            with self._tx_lock, contextlib.suppress(ValueError):
                self._tx_taps.remove(callback)

        return untap

    # ---- the port ----------------------------------------------------------------
    def _resolve(self) -> str:
        return discovery.resolve(self._spec) if self._is_spec else self._spec

    def _start(self, port: serial.SerialBase, url: str) -> Port:
        conn = Port(port, url)
        with self.state_lock:
            self.current = conn
            self.url = url
        conn.thread = threading.Thread(
            target=self._read_loop, args=(conn,), name=f"tilde-reader {self.port_name}", daemon=True
        )
        conn.thread.start()
        return conn

    def _set_up(self) -> None:
        with self.state_lock:
            self.error = None
            self._counters.restart_seq()
            self._counters.add("connects")
            self._up.set()

    def _read_loop(self, conn: Port) -> None:
        port = conn.port
        while not self.closing.is_set() and not conn.dead.is_set():
            try:
                data = read_some(port)
            except _READ_ERRORS as exc:
                if not self.closing.is_set():
                    self.lost(conn, exc)
                break
            if data:
                self._on_data(data, time.monotonic())

    def write(self, conn: Port, data: bytes, frames: int) -> None:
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
            self.lost(conn, exc)
            raise conn.error or DisconnectedError(f"{self.port_name}: {exc}") from exc
        with self._counters.lock:
            self._counters.stats.tx_frames += frames
            self._counters.stats.tx_bytes += len(data)

    # ---- losing it and getting it back -------------------------------------------
    def lost(self, conn: Port, exc: BaseException) -> None:
        with self.state_lock:
            if conn.dead.is_set():
                return
            tail = "; reconnecting in the background" if self.reconnect and not self.closing.is_set() else ""
            err = DisconnectedError(f"{self.port_name}: {exc}{tail}")
            conn.error = err
            conn.dead.set()
            current = conn is self.current
            fire = current and self._up.is_set()
            if current:
                if self.error is None:
                    self.error = err
                self._up.clear()
            if fire:
                self._down_since = time.monotonic()
                with self._counters.lock:
                    self._counters.stats.disconnects += 1
                    self._counters.stats.last_disconnect = str(exc)
            if current and self.reconnect and not self.closing.is_set() and not self._supervising:
                self._supervising = True
                self._supervisor = threading.Thread(
                    target=self._supervise, name=f"tilde-reconnect {self.port_name}", daemon=True
                )
                self._supervisor.start()
        self._on_down(err)
        if fire:
            self._call_hooks(self._disconnect_hooks, err)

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
        old = self.current
        if old is not None:
            old.shut(join_s=1.0)
        lo, hi = self._backoff
        delay = lo
        while not self.closing.is_set():
            self._counters.add("reconnect_attempts")
            try:
                port, url = self._reopen()
            except (TildeError, OSError, ValueError, serial.SerialException) as exc:
                log.debug("tilde_sdk: reconnect to %s: %s", self.port_name, exc)
                if self.closing.wait(delay):
                    return
                delay = min(delay * 1.5, hi)
                continue
            conn = self._start(port, url)
            try:
                info = self.handshake(conn)
            except (ProtocolMismatchError, WrongBoardError) as exc:
                self._give_up(conn, exc)
                return
            except (DeviceTimeoutError, DisconnectedError, NackError) as exc:
                log.debug("tilde_sdk: reconnect handshake on %s: %s", url, exc)
                self._drop(conn)
                if self.closing.wait(delay):
                    return
                delay = min(delay * 1.5, hi)
                continue
            if self._come_back(conn):
                self._call_hooks(self._reconnect_hooks, info)
                return

    def _come_back(self, conn: Port) -> bool:
        """Marks the link up again after a good handshake; False if it died meanwhile."""
        with self.state_lock:
            if self.closing.is_set() or conn.dead.is_set():
                return False
            down = time.monotonic() - self._down_since
            with self._counters.lock:
                self._counters.stats.reconnects += 1
                self._counters.stats.last_downtime_s = down
                self._counters.stats.total_downtime_s += down
            self._set_up()
            # From here a new loss starts a new supervisor (this one only calls hooks now).
            self._supervising = False
            return True

    def _drop(self, conn: Port) -> None:
        conn.dead.set()
        conn.shut(join_s=1.0)

    def _give_up(self, conn: Port, exc: BaseException) -> None:
        with self.state_lock:
            self.error = DisconnectedError(f"{self.port_name}: not reconnecting: {exc}")
            self._supervising = False
        self._drop(conn)
        log.warning("tilde_sdk: %s", self.error)
