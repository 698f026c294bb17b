"""`tilde config`: keep, compare and restore a host copy of a board's configuration."""

from __future__ import annotations

import argparse
import sys

from .common import Subparsers, Ui, add_command


def register(sub: Subparsers) -> None:
    p = add_command(
        sub,
        "config",
        _config,
        "keep, compare or restore the host copy of a board's configuration (an upload erases the board's)",
        "save: read every writable parameter and write <dir>/<kind>-<uid>.json (the SDK also does this on "
        "every CONFIG_STORE SAVE, and `tilde flash` before an upload). diff: what restoring would change. "
        "restore: write the copy back and store it on the board (the DeltaHand must be in IDLE).",
    )
    p.add_argument("action", choices=("save", "diff", "restore"))
    p.add_argument("port", help="the board's port or spec")
    p.add_argument("--dir", default=None, help="folder of the copies (default: ~/.config/tilde/boards)")
    p.add_argument("--file", default=None, help="restore or compare this copy instead of the board's own")
    p.add_argument("--yes", action="store_true", help="restore without asking")


def confirm(lines: list[str], ui: Ui, question: str) -> bool:
    """Shows what would change and asks; off a terminal the answer is no."""
    for line in lines:
        ui.line(f"  {line}")
    if not sys.stdin.isatty():
        ui.note("not a terminal: not restored (pass --yes, or --restore-config yes)")
        return False
    reply = input(f"{question} [Y/n] ").strip().lower()
    return reply in ("", "y", "yes")


def _config(args: argparse.Namespace, ui: Ui) -> int:
    from ..link import config_copy as cc
    from ..link.open_board import open_board

    with open_board(args.port) as dev:
        if args.action == "save":
            ui.line(str(cc.save_copy(dev, args.dir)))
            return 0
        copy = cc.load_copy(args.file) if args.file else cc.find_copy(dev, args.dir)
        if copy is None:
            ui.error(f"no copy of this board's configuration in {args.dir or cc.default_dir()}")
            return 1
        lines = cc.differences(copy, cc.read_values(dev))
        ui.note(f"copy {copy.path} (firmware {copy.firmware})")
        if args.action == "diff" or not lines:
            for line in lines or ["the board holds the copy's values"]:
                ui.line(f"  {line}")
            return 0
        if not args.yes and not confirm(lines, ui, "write these values to the board and store them?"):
            return 1
        done = cc.restore_copy(dev, copy)
        ui.note(f"restored and stored {len(done)} parameters")
        return 0
