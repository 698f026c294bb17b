"""``tilde-policy run``: a trained policy closed-loop on a DeltaHand (thin over tilde_policy.runner).

    tilde-policy run --checkpoint runs/dp --deltahand deltahand --camera in_hand=http://pi.local:8080/stream \\
        --duration 60 --log run.jsonl

`--camera NAME=SPEC` names each camera the policy was trained with; SPEC is anything
`tilde_sdk.camera.open_camera` takes, or `virtual` for the virtual rig's FK-drawn in-hand camera.
"""

from __future__ import annotations

import argparse
import contextlib
from collections.abc import Sequence
from typing import Any

from rich.console import Console

from tilde_policy.config.configuration_runner import RunnerConfig
from tilde_policy.runner import PolicyRunner, RunResult, load_policy
from tilde_sdk.camera import Camera, open_camera
from tilde_sdk.clients.deltahand import DeltaHand
from tilde_sdk.link.open_board import open_board
from tilde_sdk.sim.hand_camera import hand_camera


def parse_camera_specs(specs: Sequence[str]) -> dict[str, str]:
    """["in_hand=0", ...] -> {"in_hand": "0"}; a bare SPEC names the camera "in_hand"."""
    out: dict[str, str] = {}
    for s in specs:
        name, sep, spec = s.partition("=")
        if not sep:
            name, spec = "in_hand", s
        if not name or not spec:
            raise SystemExit(f"--camera: expected NAME=SPEC, got {s!r}")
        if name in out:
            raise SystemExit(f"--camera: {name!r} given twice")
        out[name] = spec
    return out


def open_cameras(specs: dict[str, str], hand: DeltaHand, fps: float | None = None) -> dict[str, Camera]:
    """The cameras, not started. `virtual` draws the hand's fingertips by FK (the virtual rig's camera)."""
    return {
        name: hand_camera(hand, fps=fps or 30.0, name=name)
        if spec == "virtual"
        else open_camera(spec, name=name, fps=fps)
        for name, spec in specs.items()
    }


def add_run_parser(sub: Any) -> None:
    p = sub.add_parser("run", help="run a trained policy closed-loop on a DeltaHand")
    p.add_argument("--checkpoint", required=True, help="checkpoint or run directory (its latest checkpoint)")
    p.add_argument(
        "--deltahand", default="deltahand", help="board spec (path, serial:SN, deltahand, virtual:deltahand)"
    )
    p.add_argument("--camera", action="append", default=[], metavar="NAME=SPEC", help="one per camera the policy uses")
    p.add_argument("--duration", type=float, default=None, help="seconds (default: until Ctrl-C)")
    add_runner_args(p, log_help="JSON-lines log of chunks, stalls and the stop")


def add_runner_args(p: argparse.ArgumentParser, log_help: str) -> None:
    """The policy and runner flags, shared by `run` and `dagger`."""
    p.add_argument("--control-hz", type=float, default=50.0)
    p.add_argument("--ddim-steps", type=int, default=None, help="DDIM steps (diffusion policies)")
    p.add_argument("--max-state-age", type=float, default=0.25, help="s; an older JOINT_STATE stops the hand")
    p.add_argument("--max-frame-age", type=float, default=0.5, help="s; an older camera frame stops the hand")
    p.add_argument("--raw-weights", action="store_true", help="the raw weights, not the EMA ones")
    p.add_argument("--device", default="cpu")
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    p.add_argument("--log", default=None, help=log_help)


def runner_config(args: argparse.Namespace) -> RunnerConfig:
    return RunnerConfig(
        control_hz=args.control_hz,
        max_state_age_s=args.max_state_age,
        max_frame_age_s=args.max_frame_age,
        num_inference_steps=args.ddim_steps,
        device=args.device,
        log_path=args.log,
    )


def cmd_run(args: argparse.Namespace) -> int:
    con = Console(highlight=False)
    lp = load_policy(args.checkpoint, ema=not args.raw_weights, device=args.device)
    specs = parse_camera_specs(args.camera)
    missing = [c for c in lp.cameras if c not in specs]
    if missing:
        raise SystemExit(f"the policy uses cameras {list(lp.cameras)}: give --camera for {missing}")
    cfg = runner_config(args)
    con.print(f"policy {lp.source}: cameras {list(lp.cameras) or 'none (state only)'}, step {lp.step_s * 1e3:.0f} ms")
    with contextlib.ExitStack() as stack:
        hand = stack.enter_context(open_board(args.deltahand, DeltaHand))
        cams = open_cameras({c: specs[c] for c in lp.cameras}, hand)
        for cam in cams.values():
            stack.enter_context(cam)
            cam.wait_first(10.0)
        hand.position_mode()
        result = PolicyRunner(lp, hand, cams, cfg).run(duration_s=args.duration)  # Ctrl-C stops it, holding
    _report(con, result)
    return 0 if result.ok else 1


def _report(con: Console, r: RunResult) -> None:
    colour = "green" if r.ok else "red"
    con.print(f"[{colour}]stopped: {r.stop_reason}[/] {r.detail}".rstrip())
    con.print(f"  {r.stats}")
    con.print(f"  hand {'held at its measured pose' if r.held else '[red]could not be told to hold'}")
