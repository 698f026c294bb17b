"""`tilde sim`: the virtual rig, its two ports printed, a scripted operator moving the sliders."""

from __future__ import annotations

import argparse
import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

from .common import Subparsers, Ui, add_command


def register(sub: Subparsers) -> None:
    p = add_command(
        sub,
        "sim",
        _sim,
        "start the virtual rig (TeleHand in simavr + virtual DeltaHand) and print its ports",
        "Starts the virtual rig and prints `TELEHAND <port>` and `DELTAHAND <port>`; connect any tilde "
        "command or script to them. Runs until Ctrl-C (or --seconds).",
    )
    p.add_argument("--seconds", type=float, default=None, help="stop after this long (default: until Ctrl-C)")
    p.add_argument("--no-operator", action="store_true", help="leave the sliders still (no scripted operator)")
    p.add_argument("--unwired", action="store_true", help="no twin cable: each board's twin port is a free pty")
    p.add_argument("--amplitude", type=float, default=4.0, help="operator's sine amplitude, mm (default 4)")
    p.add_argument("--seed", type=int, default=None, help="the virtual DeltaHand's noise seed")


@contextmanager
def _stop_on_signals() -> Iterator[threading.Event]:
    """Ctrl-C (and SIGTERM) set an event instead of raising KeyboardInterrupt: raised at an arbitrary
    bytecode, it can land inside Popen.poll() between taking and freeing its waitpid lock, and the
    simulators' shutdown then blocks for ever in wait(). A second Ctrl-C still interrupts."""
    stop = threading.Event()

    def handler(_sig: int, _frame: FrameType | None) -> None:
        if stop.is_set():
            raise KeyboardInterrupt
        stop.set()

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _sim(args: argparse.Namespace, ui: Ui) -> int:
    from ..sim.rig import VirtualRig, sine_pose

    with _stop_on_signals() as stop, VirtualRig(wired=not args.unwired, seed=args.seed) as rig:
        ui.line(f"TELEHAND {rig.telehand_port}")
        ui.line(f"DELTAHAND {rig.deltahand_port}")
        if args.unwired:
            ui.line(f"TELEHAND_TWIN {rig.telehand_sim.uart1}")
            ui.line(f"DELTAHAND_TWIN {rig.deltahand_sim.twin}")
        if not args.no_operator:
            rig.operator.play(sine_pose(amplitude_mm=args.amplitude))
        ui.note(f"virtual rig running (logs in {rig.workdir}); e.g. `tilde monitor {rig.deltahand_port}`; Ctrl-C stops")
        end = None if args.seconds is None else time.monotonic() + args.seconds
        while end is None or time.monotonic() < end:
            if stop.wait(0.1):
                ui.note("stopping the virtual rig")
                break
            if not (rig.telehand_sim.alive and rig.deltahand_sim.alive) or rig.operator.error:
                ui.error(
                    f"the virtual rig stopped: {rig.operator.error or 'a simulator exited'}; logs in {rig.workdir}"
                )
                return 1
    return 0
