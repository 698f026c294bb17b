"""`tilde-policy run`: a trained policy closed-loop on a DeltaHand (thin over tilde_policy.runner).

    tilde-policy run --checkpoint runs/dp --deltahand deltahand --camera in_hand=http://pi.local:8080/stream \\
        --duration 60 --log run.jsonl [--view | --view-save run.rrd]

`--camera NAME=SPEC` names each camera the policy was trained with; SPEC is anything
`tilde_sdk.camera.open_camera` takes, or `virtual` for the virtual rig's FK-drawn in-hand camera.
`--view` shows the run in Rerun as `tilde teleop --view` does (the policy's targets as the joints'
`action` series); rerun-sdk is the SDK's optional extra `view`.
"""

from __future__ import annotations

import argparse
import contextlib

from rich.console import Console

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
from tilde_policy.runner import PolicyRunner, RunResult
from tilde_sdk.cli.view import add_view_flags, live_view
from tilde_sdk.clients.deltahand import DeltaHand
from tilde_sdk.link.open_board import open_board


def register(sub: Subparsers) -> None:
    p = add_command(sub, "run", _run, "run a trained policy closed-loop on a DeltaHand")
    add_policy_args(p)
    p.add_argument("--duration", type=float, default=None, help="seconds (default: until Ctrl-C)")
    add_runner_args(p, log_help="JSON-lines log of chunks, stalls and the stop")
    add_view_flags(p)


def _run(args: argparse.Namespace) -> int:
    con = Console(highlight=False)
    lp, specs = load_policy_and_cameras(args)
    cfg = runner_config(args)
    con.print(f"policy {lp.source}: cameras {list(lp.cameras) or 'none (state only)'}, step {lp.step_s * 1e3:.0f} ms")
    with contextlib.ExitStack() as stack:
        try:
            view = stack.enter_context(live_view(args, "policy run", list(lp.cameras)))
        except ImportError as exc:  # rerun-sdk missing: the message names the extra
            raise CliError(str(exc)) from exc
        hand = stack.enter_context(open_board(args.deltahand, DeltaHand))
        cams = start_policy_cameras(stack, lp, specs, hand)
        if view is not None:
            view.attach(hand)
            for cam in cams.values():
                view.attach_camera(cam)
        hand.position_mode()
        runner = PolicyRunner(lp, hand, cams, cfg, on_send=view.action if view is not None else None)
        result = runner.run(duration_s=args.duration)  # Ctrl-C stops it, holding
    _report(con, result)
    return 0 if result.ok else 1


def _report(con: Console, r: RunResult) -> None:
    colour = "green" if r.ok else "red"
    con.print(f"[{colour}]stopped: {r.stop_reason}[/] {r.detail}".rstrip())
    con.print(f"  {r.stats}")
    con.print(f"  hand {'held at its measured pose' if r.held else '[red]could not be told to hold'}")
