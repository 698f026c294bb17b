"""`tilde fuzz PORT`: hostile input against a live board, with exact accounting of what it counted."""

from __future__ import annotations

import argparse

from .common import Subparsers, Ui, add_command


def register(sub: Subparsers) -> None:
    p = add_command(
        sub,
        "fuzz",
        _fuzz,
        "fuzz a board's host link and check it survived (rates, PINGs, limits, exact error counters)",
        "Sends mutated frames, garbage and refused-but-valid frames between valid commands, then checks "
        "the board kept its stream rate, answered every PING, never exceeded its limits and counted every "
        "rejected frame exactly as the protocol says. Nothing else may use the board meanwhile. Exit 1 if "
        "any check failed.",
    )
    p.add_argument("port", help="port, pyserial URL or board spec (serial:<SN>, deltahand, virtual:telehand)")
    p.add_argument("--seconds", type=float, default=10.0, help="board seconds to fuzz (default 10)")
    p.add_argument("--seed", type=int, default=0, help="random seed: the same seed repeats a run (default 0)")
    p.add_argument("--rate-bytes", type=float, default=8000.0, help="fuzz bytes per board second (default 8000)")


def _fuzz(args: argparse.Namespace, ui: Ui) -> int:
    from ..link.open_board import open_board
    from ..tools.fuzz import run_fuzz

    with open_board(args.port) as dev, ui.err.status(f"fuzzing {args.port} ...") as status:
        report = run_fuzz(
            dev, seconds=args.seconds, seed=args.seed, rate_bytes_s=args.rate_bytes, progress=status.update
        )
    ui.out.print(report.render(), highlight=False, markup=False)
    return 0 if report.ok else 1
