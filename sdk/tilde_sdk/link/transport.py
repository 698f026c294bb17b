"""Opening ports: device paths, ptys of the virtual boards, and pyserial URLs.

`open_port` opens anything `serial.serial_for_url` takes: /dev/ttyACM0,
/dev/serial/by-id/usb-..., a pty (or a symlink to one), socket://host:port (the
virtual boards' TCP ports), loop://, rfc2217://. `read_some` reads whatever is
there in one call, also on sockets (pyserial's socket port reports at most one byte
waiting, which would cost one Python call per byte). Board specs (serial:<SN>,
vid:pid, virtual:deltahand) are resolved by `tilde_sdk.link.discovery`.
"""

from __future__ import annotations

import os
import select
import stat
from dataclasses import dataclass

import serial

from ..errors import PortOpenError

DEFAULT_BAUD = 1_000_000
READ_CHUNK = 1 << 16


def is_url(name: str) -> bool:
    """A pyserial URL (scheme://...), as opposed to a device path."""
    return "://" in name


def open_port(url: str, baudrate: int = DEFAULT_BAUD, read_timeout: float = 0.02) -> serial.SerialBase:
    """Opens `url`: a path (/dev/ttyACM0, /dev/serial/by-id/..., a pty) or a pyserial URL
    (socket://host:port, loop://, rfc2217://...). Reads time out quickly so a reader
    thread can notice a close. Raises PortOpenError (a serial.SerialException) with a
    hint when the port cannot be opened."""
    try:
        port = serial.serial_for_url(url, baudrate=baudrate, timeout=read_timeout, write_timeout=1.0, do_not_open=True)
        port.open()
    except (serial.SerialException, OSError, ValueError) as exc:
        raise PortOpenError(url, exc) from exc
    return port


def read_some(port: serial.SerialBase, limit: int = READ_CHUNK) -> bytes:
    """Whatever the port has, up to `limit` bytes; waits up to the port's timeout for the
    first byte. Raises serial.SerialException (or OSError) when the port is gone."""
    sock = getattr(port, "_socket", None)
    if sock is not None and type(port).__module__.endswith("protocol_socket"):
        ready, _, _ = select.select([sock], [], [], port.timeout)
        if not ready:
            return b""
        try:
            data: bytes = sock.recv(limit)
        except BlockingIOError:
            return b""
        if not data:
            raise serial.SerialException("socket disconnected")
        return data
    fd = getattr(port, "fd", None)
    if isinstance(fd, int) and type(port).__module__ == "serial.serialposix":
        # One select and one read per wakeup: pyserial's read() adds an ioctl for
        # in_waiting, a Timeout object and a second select, which doubled the SDK's CPU
        # at 2 x 1 kHz of frames.
        ready, _, _ = select.select([fd], [], [], port.timeout)
        if not ready:
            return b""
        try:
            data = os.read(fd, limit)
        except BlockingIOError:
            return b""
        if not data:
            raise serial.SerialException("device reports readiness to read but returned no data (unplugged?)")
        return data
    waiting = port.in_waiting
    return bytes(port.read(min(max(1, waiting), limit)))


@dataclass(frozen=True)
class NodeIdentity:
    """Which device node a path named when it was opened (for ptys, whose numbers are
    reused by the kernel: a new /dev/pts/N is another terminal, never the old one)."""

    path: str
    ctime_ns: int
    rdev: int


def pty_identity(name: str) -> NodeIdentity | None:
    """The identity of a /dev/pts/N path named directly (not through a symlink), else None."""
    if is_url(name) or os.path.islink(name):
        return None
    real = os.path.realpath(name)
    if not real.startswith("/dev/pts/"):
        return None
    try:
        st = os.stat(real)
    except OSError:
        return None
    if not stat.S_ISCHR(st.st_mode):
        return None
    return NodeIdentity(real, st.st_ctime_ns, st.st_rdev)


def same_node(ident: NodeIdentity) -> bool:
    """Whether `ident.path` still names the very node it named before."""
    try:
        st = os.stat(ident.path)
    except OSError:
        return False
    return st.st_ctime_ns == ident.ctime_ns and st.st_rdev == ident.rdev


__all__ = ["DEFAULT_BAUD", "NodeIdentity", "is_url", "open_port", "pty_identity", "read_some", "same_node"]
