"""`tilde teleop`: engage the twin safely, then the TeleHand drives the DeltaHand until Ctrl-C."""

from __future__ import annotations

import argparse
import contextlib
import time

from rich.progress import BarColumn, Progress, TextColumn

from .common import Subparsers, Ui, add_command
from .render import snapshot_view
from .view import add_view_flags, live_view


def register(sub: Subparsers) -> None:
    p = add_command(
        sub,
        "teleop",
        _teleop,
        "teleoperate: check, ramp and engage the twin, then the TeleHand drives the DeltaHand",
        "Checks the poses (refusing a large mismatch), ramps the DeltaHand to the TeleHand in bounded steps, "
        "then follows: over the twin cable (direct) or relayed by this host (--relay). Ctrl-C stops; the "
        "DeltaHand then holds where it is (or goes IDLE with --idle).",
    )
    p.add_argument("--telehand", required=True, help="the TeleHand's port or spec")
    p.add_argument("--deltahand", required=True, help="the DeltaHand's port or spec")
    p.add_argument("--relay", action="store_true", help="relay through the host instead of the twin cable")
    p.add_argument("--max-mismatch", type=float, default=None, help="refuse to engage beyond this, mm (default 4)")
    p.add_argument("--seconds", type=float, default=None, help="stop after this long (default: until Ctrl-C)")
    p.add_argument("--idle", action="store_true", help="switch the DeltaHand IDLE when stopping")
    add_view_flags(p)


def _teleop(args: argparse.Namespace, ui: Ui) -> int:
    from ..clients.deltahand import DeltaHand
    from ..clients.telehand import TeleHand
    from ..link.open_board import open_board
    from ..tools.monitor import Monitor
    from ..twin import DEFAULT_MAX_MISMATCH_MM, EngageProgress, Relay, engage
    from ..twin.engage import TwinMode

    limit = DEFAULT_MAX_MISMATCH_MM if args.max_mismatch is None else args.max_mismatch
    with contextlib.ExitStack() as stack:
        view = stack.enter_context(live_view(args, "teleop"))
        tele = open_board(args.telehand, TeleHand)
        stack.callback(tele.close)
        hand = open_board(args.deltahand, DeltaHand)
        stack.callback(hand.close)
        follower = None
        if view is not None:
            view.attach(tele)
            view.attach(hand)
            if args.relay:  # the relayed targets are the host's actions
                follower = Relay(tele, hand, on_forward=view.forwarded)
        bar = Progress(TextColumn("engage {task.fields[phase]:<9}"), BarColumn(), TextColumn("{task.description}"))
        task = bar.add_task("", total=None, phase="link")

        def show(p: EngageProgress) -> None:
            if p.phase == "ramp" and bar.tasks[task].total is None:
                bar.update(task, total=max(p.remaining_mm, 1e-3))
            total = bar.tasks[task].total or 1.0
            done = total if p.phase == "following" else total - p.remaining_mm
            bar.update(task, completed=done, phase=p.phase, description=f"{p.remaining_mm:.2f} mm to go")

        with bar:
            mode: TwinMode = "relay" if args.relay else "direct"
            engaged = engage(tele, hand, mode, max_mismatch_mm=limit, on_progress=show, follower=follower)
        rep = engaged.report
        ui.note(f"engaged ({rep.mode}) in {rep.ramp_s:.2f} s; worst initial mismatch {rep.initial.max_abs_mm:.2f} mm")
        if rep.link is not None:
            ui.note(str(rep.link))
        mon = Monitor(hand)
        end = None if args.seconds is None else time.monotonic() + args.seconds
        try:
            with ui.live() as live:
                for snap in mon.watch(seconds=args.seconds, period=0.25):
                    live.update(snapshot_view(snap))
                    if end is not None and time.monotonic() >= end:
                        break
        except KeyboardInterrupt:
            pass
        finally:
            engaged.stop(idle=args.idle)
        if isinstance(engaged.follower, Relay):
            ui.out.print(str(engaged.follower.stats()))
    return 0
