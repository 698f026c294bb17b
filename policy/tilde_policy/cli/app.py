"""`tilde-policy`: the parser of every command, and the one place errors become exit codes.

    tilde-policy train --data demos.zarr --out runs/dp --policy dp [--steps N | --epochs N] [--resume DIR]
    tilde-policy finetune --from runs/dp --data demos.zarr corrections.zarr --out runs/dp-ft --steps N
    tilde-policy distill --teacher runs/dp --out runs/cp [--steps N] [--sampling-steps 1]
    tilde-policy run --checkpoint runs/dp --deltahand deltahand --camera in_hand=SPEC [--duration S]
    tilde-policy dagger --checkpoint runs/dp --deltahand SPEC --telehand SPEC --camera in_hand=SPEC --out corrections

Runs under ``torchrun --nproc_per_node=N -m tilde_policy.cli train ...`` unchanged (see docs/policy.md).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import torch

from tilde_policy.checkpoint import CheckpointError
from tilde_policy.cli import dagger, distill, finetune, run, train
from tilde_policy.cli.common import CliError

COMMANDS = (train, finetune, distill, run, dagger)

# Exit codes: 0 ok, 1 the command failed (or could not go on as asked), 2 bad usage (argparse), 130 Ctrl-C.
EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 1, 2, 130


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tilde-policy",
        description="train a policy on a replay buffer, fine-tune one on demos plus corrections, or distil "
        "a few-step one from a diffusion policy; "
        "run it closed-loop on a DeltaHand, or correct it by teleop (DAgger)",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for mod in COMMANDS:
        mod.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Runs one command; returns its exit code (never raises SystemExit)."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help, usage errors
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    if getattr(args, "threads", None) is not None:
        torch.set_num_threads(args.threads)
    try:
        return int(args.handler(args))
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (CliError, CheckpointError) as exc:
        print(f"tilde-policy {args.command}: {exc}", file=sys.stderr)
        return EXIT_FAILED
