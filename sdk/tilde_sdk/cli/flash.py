"""`tilde flash`: PlatformIO upload of the right env to the right port."""

from __future__ import annotations

import argparse

from .common import Subparsers, Ui, add_command


def register(sub: Subparsers) -> None:
    p = add_command(
        sub,
        "flash",
        _flash,
        "flash firmware with PlatformIO (`pio run -e ENV -t upload --upload-port PORT`)",
        "Flashes a board with PlatformIO (pip install 'tilde_sdk[flash]'). With no --env the board on "
        "--port (or the one connected board) is recognised by its USB id; with no --port the one board "
        "of the env's kind is used. The board's configuration is copied to the host first (an upload "
        "erases what the Feather stores) and offered back when the board returns on defaults.",
    )
    p.add_argument("--env", help="PlatformIO env or board: telehand/megaatmega2560, deltahand/adafruit_feather_m0")
    p.add_argument("--port", help="serial port of the board")
    p.add_argument("--dry-run", action="store_true", help="print the pio command, run nothing")
    p.add_argument("--pio", help="the pio executable (default: pio on PATH)")
    p.add_argument("--project-dir", help="the Tilde checkout holding platformio.ini")
    p.add_argument(
        "--restore-config",
        choices=("ask", "yes", "no"),
        default="ask",
        help="after the upload, write the kept configuration back if the board lost it (default: ask)",
    )
    p.add_argument("--config-dir", default=None, help="folder of the configuration copies")


def _flash(args: argparse.Namespace, ui: Ui) -> int:
    from ..tools.flash import find_pio, flash_keeping_config, plan_flash
    from .config import confirm

    plan = plan_flash(args.env, args.port, project=args.project_dir, pio=args.pio or "pio")
    if args.dry_run:
        ui.line(plan.shell())
        return 0
    exe = find_pio(args.pio)
    ui.note(f"flashing {plan.env.name} ({plan.env.board}) on {plan.port or 'the port PlatformIO finds'}")

    def ask(lines: list[str]) -> bool:
        if args.restore_config != "ask":
            return bool(args.restore_config == "yes")
        ui.note("the board came back on defaults; the kept configuration differs in:")
        return confirm(lines, ui, "restore it?")

    result = flash_keeping_config(plan, ask=ask, pio=exe, config_dir=args.config_dir)
    for note in result.notes:
        ui.note(note)
    return result.returncode
