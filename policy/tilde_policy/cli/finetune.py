"""`tilde-policy finetune --from runs/dp --data demos.zarr corrections.zarr --out runs/dp-ft --steps N`:
continue from a checkpoint on demos plus corrections, in its action space (thin over tilde_policy.train_jobs)."""

from __future__ import annotations

import argparse

from tilde_policy.cli.common import Subparsers, add_command, add_train_args, train_overrides
from tilde_policy.train_jobs import finetune


def register(sub: Subparsers) -> None:
    f = add_command(sub, "finetune", _finetune, "continue from a checkpoint on demos plus corrections")
    f.add_argument("--from", dest="from_ckpt", required=True, help="checkpoint dir (or a run dir: its latest)")
    f.add_argument("--data", nargs="+", required=True, help="replay buffers (demos, corrections, ...)")
    f.add_argument("--out", required=True)
    f.add_argument("--raw-weights", action="store_true", help="start from the raw weights, not the EMA ones")
    add_train_args(f)


def _finetune(args: argparse.Namespace) -> int:
    finetune(
        args.from_ckpt, args.data, args.out, train_overrides(args), raw_weights=args.raw_weights,
        progress=not args.no_progress,
    )  # fmt: skip
    return 0
