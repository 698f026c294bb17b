"""`tilde list` and `tilde info PORT`."""

from __future__ import annotations

import argparse

from .common import Subparsers, Ui, add_command
from .render import info_table, table


def register(sub: Subparsers) -> None:
    p = add_command(sub, "list", _list, "list connected boards: serial ports and running virtual boards")
    p.add_argument("--all", action="store_true", help="also serial ports whose USB id names no board")
    p = add_command(sub, "info", _info, "show a board's INFO: kind, firmware, protocol, schema hash, uid")
    p.add_argument("port", help="port, pyserial URL or board spec (serial:<SN>, deltahand, virtual:telehand)")
    p.add_argument("--timeout", type=float, default=0.5, help="seconds to wait for INFO (default 0.5)")


def _list(args: argparse.Namespace, ui: Ui) -> int:
    from ..link.discovery import find_boards

    boards = find_boards(include_unknown=args.all)
    rows = [
        (b.url, b.kind or "-", b.board or b.description or "-", b.usb_id or "-", b.serial_number or "-", b.spec)
        for b in boards
    ]
    ui.out.print(table("boards", ["port", "kind", "board", "USB id", "serial", "spec"], rows))
    if not boards:
        ui.note("no boards found" + ("" if args.all else " (--all lists every serial port)"))
    return 0


def _info(args: argparse.Namespace, ui: Ui) -> int:
    from ..tools.monitor import read_info

    info = read_info(args.port, timeout=args.timeout)
    ui.out.print(info_table(info))
    return 0 if info.schema_match else 1
