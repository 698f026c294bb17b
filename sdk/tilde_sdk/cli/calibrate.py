"""`tilde calibrate PORT`: sweep every TeleHand slider end to end, live; then store the result."""

from __future__ import annotations

import argparse
import select
import sys
import time
from typing import TYPE_CHECKING

from rich.table import Table
from rich.text import Text

from .common import Subparsers, Ui, add_command
from .render import table

if TYPE_CHECKING:
    from ..clients.calibration import SliderRow
    from ..clients.telehand import Calibration


def register(sub: Subparsers) -> None:
    p = add_command(
        sub,
        "calibrate",
        _calibrate,
        "calibrate the TeleHand's sliders: park at 0 mm, sweep each end to end, store",
        "Park every slider at its 0 mm end, start, then move each slider from end to end. Press Enter when "
        "every row is ok (or give --seconds): the calibration goes to the board's EEPROM and to "
        "<dir>/telehand-<uid>.json. Ctrl-C aborts without writing anything.",
    )
    p.add_argument("port", help="the TeleHand's port or spec")
    p.add_argument("--seconds", type=float, default=None, help="sweep for this long instead of waiting for Enter")
    p.add_argument("--dir", default=None, help="folder for the calibration file (default ~/.config/tilde/calibration)")
    p.add_argument("--dry-run", action="store_true", help="show the result, write nothing")
    p.add_argument("--restore", action="store_true", help="write this board's saved file back to it, no sweep")


def _enter_pressed() -> bool:
    if not sys.stdin.isatty():
        return False
    ready, _, _ = select.select([sys.stdin], [], [], 0)
    return bool(ready) and sys.stdin.readline() is not None


def _rows_table(rows: list[SliderRow]) -> Table:
    out = []
    for r in rows:
        ok = Text("ok", style="green") if r.range_ok else Text(r.problem.split(": ", 1)[-1], style="yellow")
        inv = "yes" if r.inverted else ""
        out.append((str(r.slider), r.pin_name, str(r.joint), str(r.raw_min), str(r.raw_now), str(r.raw_max), inv, ok))
    return table("sliders (raw counts)", ["slider", "pin", "joint", "min", "now", "max", "inverted", ""], out)


def _cal_table(cal: Calibration) -> Table:
    rows = [
        (str(s), str(lo), str(hi), "yes" if inv else "", str(j))
        for s, (lo, hi, inv, j) in enumerate(zip(cal.raw_min, cal.raw_max, cal.invert, cal.joint_map, strict=True))
    ]
    return table("calibration", ["slider", "raw min", "raw max", "invert", "joint"], rows)


def _calibrate(args: argparse.Namespace, ui: Ui) -> int:
    from ..clients.calibration import CalibrationSession, restore
    from ..clients.telehand import TeleHand
    from ..link.open_board import open_board

    tele = open_board(args.port, TeleHand)
    with tele:
        if args.restore:
            cal = restore(tele, args.dir)
            ui.out.print(f"restored the saved calibration: {cal.to_dict()}")
            return 0
        with CalibrationSession(tele) as session:
            ui.note("move every slider from end to end; press Enter when all rows are ok (Ctrl-C aborts)")
            end = None if args.seconds is None else time.monotonic() + args.seconds
            with ui.live(refresh_per_second=8) as live:
                while end is None or time.monotonic() < end:
                    live.update(_rows_table(session.update()))
                    if end is None and _enter_pressed():
                        break
            cal = session.result()
            ui.out.print(_cal_table(cal))
            if args.dry_run:
                ui.note("--dry-run: nothing written")
                return 0
            path = session.save(args.dir)
    ui.out.print(f"stored on the board (EEPROM) and in {path}")
    return 0
