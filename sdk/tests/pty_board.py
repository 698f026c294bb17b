"""A scripted board on the master side of a pty, for tests that talk to it through the
real Device (test_device, test_device_faults, test_recorder).

PtyBoard owns the pty pair, the outgoing sequence number, the MCU clock and a thread
that reads and decodes what the host writes. HELLO is answered with the `info` the
subclass gives, PING with the board's clock, each naming its request's seq; a subclass answers the rest in `handle`
(falling back to `super().handle`) and sends streams from `tick`, called on every
pass of the loop (about every 0.5 ms).
"""

from __future__ import annotations

import dataclasses
import os
import threading
import time

from tilde_sdk.protocol import Message, StreamDecoder, encode
from tilde_sdk.protocol import messages as m


class PtyBoard:
    """A fake board on a pty: `port` is the path the host opens."""

    POLL_S = 0.0005

    def __init__(self, info: m.Info, *, clock_scale: float = 1.0, name: str | None = None) -> None:
        self.master, self.slave = os.openpty()
        self.port = os.ttyname(self.slave)  # kept open: reads on the master fail while no slave is
        self.info = info
        self.clock_scale = clock_scale  # MCU microseconds per host microsecond
        self.t0 = time.monotonic()
        self.seq = 0
        self.stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def mcu_us(self, now: float | None = None) -> int:
        """The board's u32 microsecond clock at host time `now` (default: now)."""
        host = time.monotonic() if now is None else now
        return int((host - self.t0) * 1e6 * self.clock_scale) & 0xFFFFFFFF

    def send(self, msg: Message) -> None:
        os.write(self.master, encode(msg, self.seq))
        self.seq = (self.seq + 1) & 0xFFFF

    def handle(self, msg: Message, seq: int) -> None:
        """Answers one message from the host, `seq` being its sequence number."""
        if isinstance(msg, m.Hello):
            self.send(dataclasses.replace(self.info, request_seq=seq))
        elif isinstance(msg, m.Ping):
            now = self.mcu_us()
            self.send(m.Pong(seq, msg.token, msg.host_time_us, now, now))

    def tick(self, now: float) -> None:
        """Called once per loop pass with the host's monotonic time: send streams here."""

    def _run(self) -> None:
        dec = StreamDecoder()
        os.set_blocking(self.master, False)
        while not self.stop.is_set():
            try:
                data = os.read(self.master, 4096)
            except BlockingIOError:
                data = b""
            except OSError:
                return  # closed
            for p in dec.feed(data):
                self.handle(p.message, p.seq)
            self.tick(time.monotonic())
            time.sleep(self.POLL_S)

    def start(self) -> None:
        self._thread.start()

    def close(self) -> None:
        self.stop.set()
        self._thread.join(timeout=2)
        os.close(self.master)
        os.close(self.slave)
