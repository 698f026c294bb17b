"""`tilde record ROOT`: record episodes (LeRobot/ALOHA style: record, reset, repeat)."""

from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path
from typing import Any

from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

from .common import Subparsers, Ui, add_command, parse_size
from .view import add_view_flags, live_view


def register(sub: Subparsers) -> None:
    p = add_command(
        sub,
        "record",
        _record,
        "record demonstrations into a recording folder (keys: n/→ save, r/← re-record, d discard, q/Esc stop)",
        "Records episodes of the boards' streams. With both boards, teleop is engaged first (twin cable, or "
        "--relay) unless --no-teleop. Each episode runs until --episode-time or a key; a reset phase follows. "
        "Keys: n or → saves, r or ← re-records, d discards, q or Esc saves and stops; Ctrl-C keeps the "
        "episode as incomplete.",
    )
    p.add_argument("root", help="the recording folder (created, or continued with --resume)")
    p.add_argument("--task", required=True, help="the task's name, stored with every episode")
    p.add_argument("--telehand", help="the TeleHand's port or spec")
    p.add_argument("--deltahand", help="the DeltaHand's port or spec")
    p.add_argument(
        "--camera",
        action="append",
        default=[],
        metavar="NAME=SPEC",
        help="record a camera: a device (0, /dev/video0), a stream URL, a file or `synthetic`; repeatable",
    )
    p.add_argument("--camera-size", help="frame size for every camera, HEIGHTxWIDTH (default: the camera's)")
    p.add_argument("--episodes", type=int, default=50, help="episodes to save (default 50)")
    p.add_argument("--episode-time", type=float, default=60.0, help="seconds per episode at most (default 60)")
    p.add_argument("--reset-time", type=float, default=10.0, help="seconds of reset between episodes (default 10)")
    p.add_argument("--resume", action="store_true", help="continue an existing recording folder")
    p.add_argument("--relay", action="store_true", help="teleop relayed by this host instead of the twin cable")
    p.add_argument("--max-mismatch", type=float, default=None, help="refuse to engage beyond this, mm (default 4)")
    p.add_argument("--no-teleop", action="store_true", help="do not engage teleop (e.g. a policy drives)")
    add_view_flags(p)


def _camera(text: str) -> tuple[str, str]:
    name, sep, spec = text.partition("=")
    if not sep or not name or not spec:
        raise ValueError(f"--camera {text!r}: expected NAME=SPEC, e.g. in_hand=http://deltahand-pi.local:8080/stream")
    return name, spec


def _record(args: argparse.Namespace, ui: Ui) -> int:
    from ..camera import open_camera
    from ..clients.deltahand import DeltaHand
    from ..clients.telehand import TeleHand
    from ..link.open_board import open_board
    from ..recorder import RecordingSession, SessionConfig, SessionStatus, TerminalKeys
    from ..twin import DEFAULT_MAX_MISMATCH_MM, Forwarded, Relay, engage

    if args.telehand is None and args.deltahand is None:
        raise ValueError("nothing to record: give --telehand and/or --deltahand")
    sessions: list[RecordingSession] = []
    cameras = [_camera(c) for c in args.camera]
    with contextlib.ExitStack() as stack:
        view = stack.enter_context(live_view(args, f"record {Path(args.root).name}", [n for n, _ in cameras]))
        tele = open_board(args.telehand, TeleHand) if args.telehand else None
        if tele is not None:
            stack.callback(tele.close)
        hand = open_board(args.deltahand, DeltaHand) if args.deltahand else None
        if hand is not None:
            stack.callback(hand.close)
        for dev in (tele, hand):
            if view is not None and dev is not None:
                view.attach(dev)
        rig: dict[str, Any] = {"telehand": args.telehand, "deltahand": args.deltahand, "teleop": "none"}
        if tele is not None and hand is not None and not args.no_teleop:
            limit = DEFAULT_MAX_MISMATCH_MM if args.max_mismatch is None else args.max_mismatch

            def forwarded(f: Forwarded) -> None:  # relayed targets are host actions: into the episode and the view
                if sessions:
                    sessions[0].log_action(f.targets_um, f.host_time)
                if view is not None:
                    view.forwarded(f)

            relay = Relay(tele, hand, on_forward=forwarded)
            follower = relay if args.relay else None
            engaged = engage(tele, hand, "relay" if args.relay else "direct", max_mismatch_mm=limit, follower=follower)
            stack.callback(engaged.stop)
            rig["teleop"] = engaged.mode
            ui.note(f"teleop engaged ({engaged.mode})")
        cfg = SessionConfig(
            root=Path(args.root),
            task=args.task,
            num_episodes=args.episodes,
            episode_time_s=args.episode_time,
            reset_time_s=args.reset_time,
            resume=args.resume,
            rig=rig,
            calibration=tele.calibration().to_dict() if tele is not None else {},
        )
        size = parse_size(args.camera_size)
        cams = [stack.enter_context(open_camera(spec, name=name, size=size)) for name, spec in cameras]
        for cam in cams:
            cam.wait_first(5.0)
            if view is not None:
                view.attach_camera(cam)
        keys = stack.enter_context(TerminalKeys()) if sys.stdin.isatty() else None
        bar = Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.fields[info]}"),
                       TimeRemainingColumn())  # fmt: skip
        task = bar.add_task("starting", total=1.0, info="")

        def show(s: SessionStatus) -> None:
            what = f"episode {s.episode_index} {s.phase}" if s.phase != "done" else "done"
            info = f"saved {s.saved}/{s.num_episodes}  " + "  ".join(f"{k} {v}" for k, v in s.samples.items())
            bar.update(task, description=what, total=max(s.limit_s, 1e-3), completed=s.elapsed_s, info=info)
            if s.event != "tick" and s.message:
                bar.console.print(s.message, style="red" if s.event in ("error", "disconnected") else "")

        session = RecordingSession(cfg, deltahand=hand, telehand=tele, cameras=cams, keys=keys, on_status=show)
        sessions.append(session)
        with ui.live(bar, err=True):
            result = session.run()
    ui.out.print(f"{len(result.saved)} saved, {len(result.discarded)} discarded, {len(result.incomplete)} incomplete "
                 f"in {args.root} (stopped by {result.stopped_by})")  # fmt: skip
    if result.error:
        ui.error(result.error)
    return 0 if result.stopped_by in ("done", "stop") else 1
