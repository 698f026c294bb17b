"""`tilde monitor PORT`: live stream rates, link errors, joints, mode and faults."""

from __future__ import annotations

import argparse

from .common import Subparsers, Ui, add_command
from .render import snapshot_view
from .view import add_view_flags, live_view


def register(sub: Subparsers) -> None:
    p = add_command(sub, "monitor", _monitor, "watch a board live: rates, lost/CRC errors, joints, mode, faults")
    p.add_argument("port", help="port, pyserial URL or board spec (serial:<SN>, deltahand, virtual:telehand)")
    p.add_argument("--seconds", type=float, default=None, help="stop after this long (default: until Ctrl-C)")
    p.add_argument("--once", action="store_true", help="print one snapshot after --period and exit")
    p.add_argument("--period", type=float, default=0.25, help="seconds between refreshes (default 0.25)")
    p.add_argument("--no-board-stats", action="store_true", help="do not ask the board for STATS")
    add_view_flags(p)


def _monitor(args: argparse.Namespace, ui: Ui) -> int:
    from ..tools.monitor import Monitor, connect

    with live_view(args, "monitor") as view, connect(args.port) as dev:
        if view is not None:
            view.attach(dev)
        mon = Monitor(dev, board_stats=not args.no_board_stats)
        if args.once:
            ui.out.print(snapshot_view(next(mon.watch(seconds=args.period, period=args.period))))
            return 0
        try:
            with ui.live() as live:
                for snap in mon.watch(seconds=args.seconds, period=args.period):
                    live.update(snapshot_view(snap))
        except KeyboardInterrupt:
            pass  # Ctrl-C is how a live monitor ends
    return 0
