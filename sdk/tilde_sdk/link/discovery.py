"""Finding boards: serial ports with their USB identity, and the running virtual boards.

    >>> from tilde_sdk import find_boards, open_board
    >>> for b in find_boards():
    ...     print(b.describe())
    /dev/serial/by-id/usb-Adafruit_Feather_M0_ABC123-if00  deltahand  Adafruit Feather M0  239A:800B  SN ABC123
    socket://127.0.0.1:40123  deltahand  virtual DeltaHand (pid 4242)
    >>> hand = open_board("serial:ABC123")          # a Device, handshake done

Board specs, accepted by `resolve`, `open_board` and `Device(...)` itself:

| spec | meaning |
| --- | --- |
| `/dev/ttyACM0`, `/dev/serial/by-id/...`, a pty | that path |
| `socket://host:port`, `loop://`, `rfc2217://...` | that pyserial URL |
| `serial:<SN>` | the USB port whose serial number is SN |
| `239a:800b` (`vid:pid`, hex) | the one USB port with that id |
| `virtual:deltahand`, `virtual:<kind>:<pid>`, `virtual` | a running virtual board (link/virtual_boards.py) |
| `deltahand`, `telehand` | the one board of that kind, real or virtual |

A spec that matches nothing raises BoardNotFoundError, one that matches several
AmbiguousBoardError naming them (and the spec that picks each). A Feather in its
bootloader (0x239A:0x000B) is listed but never opened: it cannot speak the protocol.
Name ports by /dev/serial/by-id or serial number: ttyACMn numbers change after a reset.
"""

from __future__ import annotations

import dataclasses
import os
import re
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from ..errors import AmbiguousBoardError, BoardNotFoundError
from ..protocol import messages as m
from . import virtual_boards
from .transport import is_url

BY_ID_DIR = Path("/dev/serial/by-id")

KINDS = ("deltahand", "telehand")


@dataclass(frozen=True)
class KnownUsb:
    kind: str
    board: str
    bootloader: bool = False
    clone: bool = False  # a generic bridge chip that clones use: a guess, not an identification


# USB ids of the boards (see docs: serial hygiene). Clones are optional guesses.
KNOWN_USB: dict[tuple[int, int], KnownUsb] = {
    (0x239A, 0x800B): KnownUsb("deltahand", "Adafruit Feather M0"),
    (0x239A, 0x000B): KnownUsb("deltahand", "Adafruit Feather M0 (bootloader)", bootloader=True),
    (0x2341, 0x0042): KnownUsb("telehand", "Arduino Mega 2560"),
    (0x2341, 0x0010): KnownUsb("telehand", "Arduino Mega 2560 (older board)"),
    (0x2A03, 0x0042): KnownUsb("telehand", "Arduino Mega 2560 (arduino.org)"),
    (0x1A86, 0x7523): KnownUsb("telehand", "CH340 USB serial (Mega 2560 clone?)", clone=True),
    (0x10C4, 0xEA60): KnownUsb("telehand", "CP2102 USB serial (Mega 2560 clone?)", clone=True),
}

BOARD_KIND_NAMES: dict[int, str] = {
    int(m.BoardKind.DELTAHAND): "deltahand",
    int(m.BoardKind.VIRTUAL_DELTAHAND): "deltahand",
    int(m.BoardKind.TELEHAND): "telehand",
    int(m.BoardKind.VIRTUAL_TELEHAND): "telehand",
}

_VIDPID = re.compile(r"^(?:0x)?([0-9a-fA-F]{4}):(?:0x)?([0-9a-fA-F]{4})$")


class PortInfo(Protocol):
    """What serial.tools.list_ports gives per port (ListPortInfo)."""

    device: str
    description: str
    vid: int | None
    pid: int | None
    serial_number: str | None
    location: str | None
    manufacturer: str | None
    product: str | None


@dataclass(frozen=True)
class BoardPort:
    """One port a board may sit on: a USB serial port or a running virtual board."""

    url: str  # what to open: the by-id link where there is one, else the device path or URL
    device: str  # /dev/ttyACM0, or the virtual board's URL
    kind: str | None = None  # "deltahand", "telehand", or None (unknown device)
    board: str = ""  # readable board name
    vid: int | None = None
    pid: int | None = None
    serial_number: str | None = None
    by_id: str | None = None
    bootloader: bool = False
    clone: bool = False
    virtual: bool = False
    sim_pid: int | None = None
    description: str = ""
    manufacturer: str | None = None
    product: str | None = None
    location: str | None = None

    @property
    def usb_id(self) -> str | None:
        return f"{self.vid:04X}:{self.pid:04X}" if self.vid is not None and self.pid is not None else None

    @property
    def spec(self) -> str:
        """The most stable spec naming this port: virtual:<kind>:<pid>, serial:<SN>, or the url."""
        if self.virtual and self.kind and self.sim_pid is not None:
            return f"virtual:{self.kind}:{self.sim_pid}"
        if self.serial_number:
            return f"serial:{self.serial_number}"
        return self.url

    @property
    def openable(self) -> bool:
        return not self.bootloader

    def describe(self) -> str:
        parts = [self.url, self.kind or "-", self.board or self.description or "unknown device"]
        if self.usb_id:
            parts.append(self.usb_id)
        if self.serial_number:
            parts.append(f"SN {self.serial_number}")
        if self.by_id and self.device != self.url:
            parts.append(f"({self.device})")
        if self.bootloader:
            parts.append("[bootloader: cannot be opened; reset the board or flash it]")
        return "  ".join(parts)


def kind_name(kind: str | int | m.BoardKind | None) -> str | None:
    """'deltahand' / 'telehand' from a name or a BoardKind; None stays None."""
    if kind is None:
        return None
    if isinstance(kind, str):
        k = kind.strip().lower()
        if k in KINDS:
            return k
        try:
            return BOARD_KIND_NAMES[int(m.BoardKind[kind.upper()])]
        except KeyError:
            raise ValueError(f"unknown board kind {kind!r}; known: {', '.join(KINDS)}") from None
    try:
        return BOARD_KIND_NAMES[int(kind)]
    except KeyError:
        raise ValueError(f"board kind {kind!r} is neither a DeltaHand nor a TeleHand") from None


def by_id_links(by_id_dir: Path | None = None) -> dict[str, str]:
    """Real device path -> its /dev/serial/by-id link (the first, by name, if several)."""
    by_id_dir = BY_ID_DIR if by_id_dir is None else by_id_dir
    out: dict[str, str] = {}
    try:
        names = sorted(os.listdir(by_id_dir))
    except OSError:
        return out
    for name in names:
        link = by_id_dir / name
        real = os.path.realpath(link)
        out.setdefault(real, str(link))
    return out


def _system_ports() -> list[PortInfo]:
    from serial.tools import list_ports

    return list(list_ports.comports())


def list_ports(ports: Iterable[PortInfo] | None = None, by_id_dir: Path | None = None) -> list[BoardPort]:
    """Every serial port the system has, identified where the USB id is known.

    `ports` (default: serial.tools.list_ports.comports()) and `by_id_dir` are there for tests."""
    links = by_id_links(by_id_dir)
    out: list[BoardPort] = []
    for p in _system_ports() if ports is None else ports:
        real = os.path.realpath(p.device)
        by_id = links.get(real)
        known = KNOWN_USB.get((p.vid, p.pid)) if p.vid is not None and p.pid is not None else None
        out.append(
            BoardPort(
                url=by_id or p.device,
                device=p.device,
                kind=known.kind if known else None,
                board=known.board if known else "",
                vid=p.vid,
                pid=p.pid,
                serial_number=p.serial_number or None,
                by_id=by_id,
                bootloader=known.bootloader if known else False,
                clone=known.clone if known else False,
                description=p.description if p.description and p.description != "n/a" else "",
                manufacturer=p.manufacturer,
                product=p.product,
                location=p.location,
            )
        )
    out.sort(key=lambda b: (b.kind is None, b.clone, b.url))
    return out


def list_virtual(kind: str | None = None) -> list[BoardPort]:
    """The running virtual boards (link/virtual_boards.py), oldest first."""
    out = []
    for e in virtual_boards.entries(kind):
        name = "virtual DeltaHand" if e.kind == "deltahand" else "virtual TeleHand"
        out.append(
            BoardPort(
                url=e.host,
                device=e.host,
                kind=e.kind,
                board=f"{name} (pid {e.pid})",
                virtual=True,
                sim_pid=e.pid,
                description=e.name,
            )
        )
    return out


def find_boards(
    kind: str | int | m.BoardKind | None = None,
    serial_number: str | None = None,
    *,
    include_virtual: bool = True,
    include_unknown: bool = False,
    ports: Iterable[PortInfo] | None = None,
    by_id_dir: Path | None = None,
) -> list[BoardPort]:
    """The boards present: USB ports with a known id (or every port with
    `include_unknown`), then the running virtual boards; filtered by kind and USB serial
    number. Bootloader ports are listed (marked) but `resolve` never picks them."""
    want = kind_name(kind)
    out: list[BoardPort] = []
    for b in list_ports(ports, by_id_dir):
        if b.kind is None and not include_unknown:
            continue
        if want is not None and b.kind != want:
            continue
        if serial_number is not None and not _sn_match(b.serial_number, serial_number):
            continue
        out.append(b)
    if include_virtual and serial_number is None:
        out += list_virtual(want)
    return out


def _sn_match(have: str | None, want: str) -> bool:
    return have is not None and have.strip().lower() == want.strip().lower()


def is_spec(name: str) -> bool:
    """Whether `name` is a board spec to resolve, not a path or URL to open as it is."""
    if is_url(name):
        return False
    low = name.strip().lower()
    if low.startswith(("serial:", "virtual:")) or low == "virtual" or _VIDPID.match(name.strip()):
        return True
    return low in KINDS and not os.path.exists(name)


def _one(spec: str, found: list[BoardPort], what: str) -> BoardPort:
    openable = [b for b in found if b.openable]
    if not openable:
        if found:
            raise BoardNotFoundError(
                spec, "only in its bootloader: " + "; ".join(b.describe() for b in found) + ". Reset it or flash it."
            )
        seen = [b.describe() for b in find_boards(include_unknown=True)]
        listing = "; ".join(seen) if seen else "no serial ports and no virtual boards"
        raise BoardNotFoundError(spec, f"no {what}. Present: {listing}")
    if len(openable) > 1:
        raise AmbiguousBoardError(
            spec,
            [f"{b.describe()} [spec {b.spec}]" for b in openable],
            "Name one by its spec, its /dev/serial/by-id path or serial:<SN>",
        )
    return openable[0]


def resolve_board(spec: str, *, ports: Iterable[PortInfo] | None = None, by_id_dir: Path | None = None) -> BoardPort:
    """The one port `spec` names (see the module doc for specs)."""
    s = spec.strip()
    low = s.lower()
    if not is_spec(s):
        # A path or URL: opened as it is; described if it is a port we know.
        real = os.path.realpath(s) if not is_url(s) else s
        for b in list_ports(ports, by_id_dir):
            if real in (os.path.realpath(b.device), os.path.realpath(b.url)):
                return dataclasses.replace(b, url=s)
        for b in list_virtual():
            if s == b.url:
                return b
        return BoardPort(url=s, device=s)
    if low.startswith("serial:"):
        sn = s[len("serial:") :]
        if not sn:
            raise ValueError("serial: needs a serial number, e.g. serial:ABC123")
        found = [b for b in list_ports(ports, by_id_dir) if _sn_match(b.serial_number, sn)]
        return _one(spec, found, f"USB port with serial number {sn}")
    mv = _VIDPID.match(s)
    if mv:
        vid, pid = int(mv.group(1), 16), int(mv.group(2), 16)
        found = [b for b in list_ports(ports, by_id_dir) if b.vid == vid and b.pid == pid]
        return _one(spec, found, f"USB port with id {vid:04X}:{pid:04X}")
    if low == "virtual" or low.startswith("virtual:"):
        rest = low.split(":")[1:]
        want = kind_name(rest[0]) if rest and rest[0] else None
        found = list_virtual(want)
        if len(rest) > 1:
            try:
                pid = int(rest[1])
            except ValueError:
                raise ValueError(f"{spec!r}: the pid after the kind must be a number") from None
            found = [b for b in found if b.sim_pid == pid]
        what = f"running virtual {want or 'board'}" + (f" with pid {rest[1]}" if len(rest) > 1 else "")
        return _one(spec, found, what + f" (registry {virtual_boards.registry_dir()})")
    # A bare kind: the one board of that kind, real or virtual.
    return _one(spec, find_boards(low, ports=ports, by_id_dir=by_id_dir), f"{low} (USB or virtual)")


def resolve(spec: str, **kwargs: Any) -> str:
    """The URL or path to open for `spec`."""
    return resolve_board(spec, **kwargs).url


__all__ = [
    "BY_ID_DIR",
    "KINDS",
    "KNOWN_USB",
    "BoardPort",
    "KnownUsb",
    "by_id_links",
    "find_boards",
    "is_spec",
    "kind_name",
    "list_ports",
    "list_virtual",
    "resolve",
    "resolve_board",
]
