"""`tilde`: the parser of every command, and the one place errors become exit codes."""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from .. import __version__
from ..errors import TildeError
from . import boards, calibrate, config, dataset, flash, fuzz, monitor, plot, record, replay, sim, teleop, view
from .common import Ui

COMMANDS = (boards, monitor, calibrate, config, teleop, record, replay, plot, view, dataset, sim, fuzz, flash)

# Exit codes: 0 ok, 1 the operation failed, 2 bad usage, 3 a needed package is missing, 130 Ctrl-C.
EXIT_FAILED, EXIT_USAGE, EXIT_MISSING, EXIT_INTERRUPTED = 1, 2, 3, 130


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="tilde",
        description="Script the Tilde DeltaHand and TeleHand: inspect, monitor, calibrate, teleoperate, "
        "record, replay, plot, view, build datasets, simulate, fuzz and flash.",
    )
    ap.add_argument("--version", action="version", version=f"tilde_sdk {__version__}")
    ap.add_argument("--debug", action="store_true", help="show the traceback of an error")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for mod in COMMANDS:
        mod.register(sub)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Runs one command; returns its exit code (never raises SystemExit)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, usage errors
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    ui = Ui()
    try:
        return int(args.handler(args, ui))
    except KeyboardInterrupt:
        ui.note("interrupted")
        return EXIT_INTERRUPTED
    except ImportError as exc:  # an optional extra, or an SDK module this install lacks
        if args.debug:
            raise
        ui.error(f"`tilde {args.command}` needs {exc.name or 'a module'}, which is not installed here ({exc})")
        return EXIT_MISSING
    except (TildeError, OSError, ValueError, RuntimeError) as exc:  # SimError is a RuntimeError
        if args.debug:
            raise
        ui.error(str(exc) if isinstance(exc, TildeError) else f"{type(exc).__name__}: {exc}")
        return EXIT_FAILED
