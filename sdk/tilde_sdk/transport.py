"""Opening ports: device paths, ptys of the virtual boards, and pyserial URLs."""

from __future__ import annotations

import serial

DEFAULT_BAUD = 1_000_000


def open_port(url: str, baudrate: int = DEFAULT_BAUD, read_timeout: float = 0.02) -> serial.SerialBase:
    """Opens `url`: a path (/dev/ttyACM0, /dev/serial/by-id/..., a pty) or a pyserial URL
    (socket://host:port, loop://, rfc2217://...). Reads time out quickly so a reader
    thread can notice a close."""
    port = serial.serial_for_url(url, baudrate=baudrate, timeout=read_timeout, write_timeout=1.0, do_not_open=True)
    port.open()
    return port
