"""`tilde replay EPISODE --deltahand PORT`: play a recorded episode's targets on the DeltaHand."""

from __future__ import annotations

import argparse

from rich.progress import BarColumn, Progress, TextColumn

from ..desired_source import DESIRED_SOURCES
from .common import Subparsers, Ui, add_command
from .render import kv_table


def register(sub: Subparsers) -> None:
    p = add_command(sub, "replay", _replay, "replay a recorded episode's targets on the DeltaHand (safe ramp first)")
    p.add_argument("episode", help="an episode folder")
    p.add_argument("--deltahand", required=True, help="the DeltaHand's port or spec")
    p.add_argument(
        "--source",
        choices=DESIRED_SOURCES,
        default="auto",
        help="which targets to play (default auto: host actions, else the TeleHand's sliders, else the hand's target)",
    )
    p.add_argument("--speed", type=float, default=1.0, help="playback speed factor (default 1)")
    p.add_argument("--idle", action="store_true", help="switch the DeltaHand IDLE at the end (default: it holds)")


def _replay(args: argparse.Namespace, ui: Ui) -> int:
    from ..clients.deltahand import DeltaHand
    from ..link.open_board import open_board
    from ..tools.replay import ReplayProgress, replay

    with open_board(args.deltahand, DeltaHand) as hand:
        bar = Progress(TextColumn("{task.fields[phase]:<5}"), BarColumn(), TextColumn("{task.percentage:>5.1f} %"))
        task = bar.add_task("", total=1.0, phase="ramp")

        def show(p: ReplayProgress) -> None:
            bar.update(task, completed=max(0.0, p.fraction), phase=p.phase)

        with bar:
            rep = replay(hand, args.episode, source=args.source, speed=args.speed, on_progress=show)
        if args.idle:
            hand.idle()
    rows = [
        ("targets from", rep.source),
        ("targets sent", str(rep.targets_sent)),
        ("ramp", f"{rep.ramp_s:.2f} s"),
        ("play", f"{rep.play_s:.2f} s (episode {rep.episode_s:.2f} s at speed {args.speed:g})"),
        ("tracking error", f"{rep.tracking_mae_mm:.3f} mm mean |position - target|"),
    ]
    ui.out.print(kv_table("replay", rows))
    return 0
