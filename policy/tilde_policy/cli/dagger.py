"""``tilde-policy dagger``: the policy drives, the person corrects (thin over DaggerSession).

    tilde-policy dagger --checkpoint runs/dp --deltahand deltahand --telehand telehand \\
        --camera in_hand=http://pi.local:8080/stream --out corrections --mode direct --build corrections.zarr \\
        --like demos.zarr
    tilde-policy finetune --from runs/dp --data demos.zarr corrections.zarr --out runs/dp-ft --steps 5000

Keys (a terminal): n or right arrow takes over / gives back, d throws a correction away
(or cancels a handover), q or Esc ends. `--gesture-joint J` adds the TeleHand gesture:
joint J's slider held at its far end (>= --gesture-mm) for --gesture-hold seconds.
On the virtual rig (`tilde sim`): --deltahand virtual:deltahand --telehand virtual:telehand
--camera virtual.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path

from rich.console import Console
from rich.live import Live

from tilde_policy.cli.common import (
    CliError,
    Subparsers,
    add_command,
    add_policy_args,
    add_runner_args,
    load_policy_and_cameras,
    runner_config,
    start_policy_cameras,
)
from tilde_policy.dagger import (
    AnyTrigger,
    DaggerConfig,
    DaggerSession,
    DaggerStatus,
    GestureTrigger,
    KeyTrigger,
    Trigger,
    build_corrections,
    status_view,
)
from tilde_sdk.clients.deltahand import DeltaHand
from tilde_sdk.clients.telehand import TeleHand
from tilde_sdk.link.open_board import open_board
from tilde_sdk.recorder import TerminalKeys


def register(sub: Subparsers) -> None:
    p = add_command(sub, "dagger", _dagger, "run a policy; pause it to correct by teleop; record the corrections")
    add_policy_args(p)
    p.add_argument("--telehand", default="telehand", help="board spec (path, serial:SN, virtual:telehand, ...)")
    p.add_argument("--out", required=True, help="the corrections' recording folder (created, or added to)")
    p.add_argument("--mode", choices=("direct", "relay"), default="direct", help="twin cable, or relayed by the host")
    p.add_argument("--task", default="dagger", help="stored with every correction")
    p.add_argument("--tag", action="append", default=[], help='extra episode tag ("dagger" is always set)')
    p.add_argument("--threshold-mm", type=float, default=1.0, help="handover: every joint within this")
    p.add_argument("--hold-s", type=float, default=0.5, help="handover: ... for this long")
    p.add_argument("--handover-timeout", type=float, default=60.0, help="s; no match by then resumes the policy")
    p.add_argument("--duration", type=float, default=None, help="s; end the session (default: until q)")
    p.add_argument("--max-correction", type=float, default=None, help="s; a longer correction is given back")
    p.add_argument("--gesture-joint", type=int, default=None, help="also take over / give back by this joint's slider")
    p.add_argument("--gesture-mm", type=float, default=19.5, help="the gesture: slider at or past this, mm")
    p.add_argument("--gesture-hold", type=float, default=1.0, help="the gesture: held this long, s")
    add_runner_args(p, log_help="the runner's JSON-lines log (appended per policy segment)")
    p.add_argument("--build", default=None, metavar="OUT.zarr", help="then build the corrections' replay buffer")
    p.add_argument("--like", default=None, metavar="DEMOS.zarr", help="--build at the demos' rate and frame size")


def _dagger(args: argparse.Namespace) -> int:
    con = Console(highlight=False, stderr=True)
    lp, specs = load_policy_and_cameras(args)
    with contextlib.ExitStack() as stack:
        hand = stack.enter_context(open_board(args.deltahand, DeltaHand))
        tele = stack.enter_context(open_board(args.telehand, TeleHand))
        cams = start_policy_cameras(stack, lp, specs, hand)
        triggers: list[Trigger] = []
        if sys.stdin.isatty():
            triggers.append(KeyTrigger(stack.enter_context(TerminalKeys())))
        if args.gesture_joint is not None:
            triggers.append(GestureTrigger(tele, args.gesture_joint, args.gesture_mm, args.gesture_hold))
        if not triggers:
            raise CliError("no trigger: run in a terminal (keys) or give --gesture-joint")
        cfg = DaggerConfig(
            Path(args.out),
            task=args.task,
            mode=args.mode,
            threshold_mm=args.threshold_mm,
            hold_s=args.hold_s,
            handover_timeout_s=args.handover_timeout,
            duration_s=args.duration,
            max_correction_s=args.max_correction,
            tags=tuple(args.tag),
            rig={"telehand": args.telehand, "deltahand": args.deltahand, "cameras": specs},
            calibration=tele.calibration().to_dict(),
        )
        con.print(f"policy {lp.source}; corrections into {cfg.root} ({cfg.mode}); tags {list(cfg.tags)}")
        live = stack.enter_context(Live(console=con, refresh_per_second=10, transient=True))

        def show(s: DaggerStatus) -> None:
            live.update(status_view(s))
            if s.event not in ("tick", "handover", "stopped") and s.message:  # the summary comes below
                con.print(s.message, style="red" if s.event == "warning" else "")

        session = DaggerSession(
            lp,
            hand,
            tele,
            cfg,
            trigger=triggers[0] if len(triggers) == 1 else AnyTrigger(*triggers),
            cameras=list(cams.values()),
            runner_config=runner_config(args),
            on_status=show,
        )
        result = session.run()  # Ctrl-C: the correction under way is kept as incomplete, the hand holds
    con.print(result.summary())
    for c in result.corrections:
        where = "saved" if c.kept else "discarded"
        con.print(f"  {where} {c.path}: {c.duration_s:.1f} s, match took {c.handover_s:.1f} s ({c.end_reason})")
    if args.build is not None and result.saved:
        sizes = set(lp.frame_sizes.values())
        report = build_corrections(
            cfg.root,
            Path(args.build),
            like=args.like,
            rate_hz=None if args.like else lp.rate_hz,
            image_size=None if args.like or len(sizes) != 1 else sizes.pop(),
            overwrite=True,  # rebuilt from the whole folder: every round's corrections
        )
        con.print(f"built {report.path}: {len(report.episodes)} correction(s), {report.steps} steps")
        demos = args.like or "DEMOS.zarr"
        con.print(f"next: tilde-policy finetune --from {lp.source} --data {demos} {report.path} --out RUN --steps N")
    return 0 if result.stopped_by in ("stop", "time limit") else 1
