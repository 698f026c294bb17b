"""Host-side copies of a board's configuration, so a firmware upload loses nothing.

`pio run -t upload` on the Feather runs bossac with --erase, which erases every flash row
after the bootloader, the stored configuration with them; the Mega's EEPROM survives an
upload through its bootloader but not a chip erase (ISP, `-t bootloader`), nor a firmware
whose record layout changed. So the SDK keeps a copy of every writable parameter on the
host, keyed by the board's uid (and its USB serial number, which outlives the TeleHand's
EEPROM-held uid), written whenever it stores the configuration and by `tilde flash` before
an upload; after one, `tilde flash` offers to put it back (docs/sdk.md, "Settings and uploads").

    path = save_copy(dev)                  # read every writable parameter, write the copy
    copy = find_copy(dev)                  # this board's copy, or None
    if needs_restore(dev) and copy:        # the board runs on defaults: no stored record
        restore_copy(dev, copy)            # write them back and CONFIG_STORE SAVE
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from ..errors import NackError, TildeError
from ..protocol import messages as m
from ..protocol.base import ParamSpec
from .discovery import list_ports

ENV_DIR = "TILDE_CONFIG_DIR"
DEFAULT_DIR = Path("~/.config/tilde/boards")
FORMAT = 1
KIND_OF_BOARD = {
    int(m.BoardKind.DELTAHAND): "deltahand",
    int(m.BoardKind.VIRTUAL_DELTAHAND): "deltahand",
    int(m.BoardKind.TELEHAND): "telehand",
    int(m.BoardKind.VIRTUAL_TELEHAND): "telehand",
}
# Written last: on the DeltaHand, TWIN_ENABLE = 1 enters TWIN mode at once.
LAST = ("TWIN_ENABLE",)

Values = dict[str, list[int]]  # parameter name -> one value, or one per joint


class Board(Protocol):
    """What a copy needs of a board's link (a Device or a client; the Device calls in here itself)."""

    info: m.Info | None

    @property
    def url(self) -> str: ...
    @property
    def port_name(self) -> str: ...
    def hello(self) -> m.Info: ...
    def get_param(self, param: str | int, index: int = 0) -> int: ...
    def set_param(self, param: str | int, value: int, index: int = 0) -> int: ...
    def store_config(self, action: m.ConfigAction = m.ConfigAction.SAVE, *, keep_copy: bool = True) -> None: ...


class ConfigCopyError(TildeError):
    """A copy cannot be read, or the board refused to take it back."""


@dataclass(frozen=True)
class ConfigCopy:
    path: Path
    kind: str
    board_uid: str
    usb_serial: str | None
    firmware: str
    saved_unix_s: float
    values: Values


def default_dir() -> Path:
    return Path(os.environ.get(ENV_DIR, str(DEFAULT_DIR))).expanduser()


def _info(dev: Board) -> m.Info:
    return dev.info if dev.info is not None else dev.hello()


def kind_of(info: m.Info) -> str:
    try:
        return KIND_OF_BOARD[info.board_kind]
    except KeyError:
        raise ConfigCopyError(f"board kind {info.board_kind} keeps no configuration the SDK knows") from None


def params_of(kind: str) -> list[ParamSpec]:
    """The writable parameters of a kind of board, in the order a restore writes them."""
    specs = [p for p in m.PARAMS.values() if kind in p.boards and not p.read_only]
    return sorted(specs, key=lambda p: (p.name in LAST, p.id))


def read_values(dev: Board) -> Values:
    """Every writable parameter of the board, as it is now."""
    kind = kind_of(_info(dev))
    return {p.name: [dev.get_param(p.id, j) for j in range(m.N_JOINTS if p.per_joint else 1)] for p in params_of(kind)}


def copy_path(kind: str, uid: str, path_dir: str | os.PathLike[str] | None = None) -> Path:
    return (Path(path_dir) if path_dir is not None else default_dir()) / f"{kind}-{uid}.json"


def usb_serial_of(dev: Board) -> str | None:
    """The USB serial number of the board's port, when the port is a USB one."""
    real = {os.path.realpath(n) for n in (dev.url, dev.port_name)}
    for p in list_ports():
        if os.path.realpath(p.device) in real and p.serial_number:
            return p.serial_number
    return None


def save_copy(dev: Board, path_dir: str | os.PathLike[str] | None = None, *, usb_serial: str | None = None) -> Path:
    """Reads the board's configuration and writes its copy (atomically); returns the file."""
    info = _info(dev)
    kind = kind_of(info)
    uid = bytes(info.board_uid).hex()
    doc = {
        "format": FORMAT,
        "kind": kind,
        "board_uid": uid,
        "usb_serial": usb_serial if usb_serial is not None else usb_serial_of(dev),
        "firmware": f"{info.fw_major}.{info.fw_minor}.{info.fw_patch}",
        "schema_hash": f"{info.schema_hash:08x}",
        "saved_unix_s": round(time.time(), 3),
        "values": read_values(dev),
    }
    path = copy_path(kind, uid, path_dir)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(doc, indent=1) + "\n")
    tmp.replace(path)  # a reader sees the old copy or the new one, never half of one
    return path


def load_copy(path: str | os.PathLike[str]) -> ConfigCopy:
    p = Path(path)
    try:
        doc: dict[str, Any] = json.loads(p.read_text())
        values = {str(k): [int(x) for x in v] for k, v in doc["values"].items()}
        return ConfigCopy(
            p,
            str(doc["kind"]),
            str(doc["board_uid"]),
            doc.get("usb_serial"),
            str(doc.get("firmware", "?")),
            float(doc.get("saved_unix_s", 0.0)),
            values,
        )
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ConfigCopyError(f"cannot read the configuration copy {p}: {e}") from e


def find_copy(
    dev: Board, path_dir: str | os.PathLike[str] | None = None, *, usb_serial: str | None = None
) -> ConfigCopy | None:
    """This board's copy: by uid, else the newest of its kind with the same USB serial number."""
    info = _info(dev)
    kind = kind_of(info)
    exact = copy_path(kind, bytes(info.board_uid).hex(), path_dir)
    if exact.is_file():
        return load_copy(exact)
    serial = usb_serial if usb_serial is not None else usb_serial_of(dev)
    if not serial:
        return None
    folder = Path(path_dir) if path_dir is not None else default_dir()
    same = [c for c in (load_copy(f) for f in folder.glob(f"{kind}-*.json")) if c.usb_serial == serial]
    return max(same, key=lambda c: c.saved_unix_s) if same else None


def needs_restore(dev: Board) -> bool:
    """True when the board found no stored configuration (or a corrupt one) at boot."""
    info = dev.hello()  # status now, not at connect
    return bool(info.status & m.Status.CALIBRATION_DEFAULTS)


def differences(copy: ConfigCopy, now: Values) -> list[str]:
    """Human-readable lines: what restoring `copy` would change."""
    out = []
    for name, want in copy.values.items():
        have = now.get(name)
        if have != want:
            out.append(f"{name}: {have} -> {want}" if have is not None else f"{name}: (unknown here) -> {want}")
    return out


def restore_copy(dev: Board, copy: ConfigCopy, *, save: bool = True) -> list[str]:
    """Writes the copy's values (every parameter this firmware knows), then stores them; returns
    what changed. Values a parameter refuses at first (a limit below the one it depends on) are
    tried again after the others; the DeltaHand must be in IDLE."""
    info = _info(dev)
    if kind_of(info) != copy.kind:
        raise ConfigCopyError(f"{copy.path} is a {copy.kind}'s copy, the board is a {kind_of(info)}")
    known = {p.name: p for p in params_of(copy.kind)}
    before = read_values(dev)
    todo = [(known[name], j, v) for name, vals in copy.values.items() if name in known for j, v in enumerate(vals)]
    todo = [t for t in todo if before[t[0].name][t[1]] != t[2]]
    todo.sort(key=lambda t: (t[0].name in LAST, t[0].id, t[1]))
    failed = _write_all(dev, todo)
    if failed:
        raise ConfigCopyError(f"the board refused {len(failed)} values of {copy.path}: " + "; ".join(failed[:4]))
    if save:
        dev.store_config(m.ConfigAction.SAVE, keep_copy=False)
    return differences(copy, before)


def _write_all(dev: Board, todo: Sequence[tuple[ParamSpec, int, int]]) -> list[str]:
    """Writes each value; refused ones go round again while any pass makes progress."""

    pending = list(todo)
    while pending:
        refused: list[tuple[ParamSpec, int, int, str]] = []
        for spec, j, v in pending:
            try:
                dev.set_param(spec.id, v, j)
            except (NackError, ValueError) as e:
                refused.append((spec, j, v, str(e)))
        if len(refused) == len(pending):
            return [f"{s.name}[{j}] = {v}: {why}" for s, j, v, why in refused]
        pending = [(s, j, v) for s, j, v, _ in refused]
    return []
