"""`tilde-policy distill --teacher runs/dp --out runs/cp [--data demos.zarr] [--steps N] [--sampling-steps 1]`:
a few-step consistency policy distilled from a diffusion policy checkpoint (thin over
tilde_policy.train_jobs.distill); `tilde-policy run --checkpoint runs/cp` runs it as any policy."""

from __future__ import annotations

import argparse
from typing import Any

from tilde_policy.cli.common import Subparsers, add_command, add_train_args, train_overrides
from tilde_policy.train_jobs import distill


def register(sub: Subparsers) -> None:
    d = add_command(sub, "distill", _distill, "distil a few-step consistency policy from a diffusion policy")
    d.add_argument("--teacher", required=True, help="diffusion policy checkpoint dir (or a run dir: its latest)")
    d.add_argument("--out", required=True, help="run directory of the student")
    d.add_argument("--data", nargs="+", default=None, help="replay buffers (default: the teacher's)")
    d.add_argument("--sampling-steps", type=int, default=None, help="the student's network passes per chunk (1)")
    d.add_argument("--grid-steps", type=int, default=None, help="teacher DDIM grid (default: its DDIM steps)")
    add_train_args(d)


def _distill(args: argparse.Namespace) -> int:
    student: dict[str, Any] = {}
    if args.sampling_steps is not None:
        student["num_inference_steps"] = args.sampling_steps
    if args.grid_steps is not None:
        student["grid_steps"] = args.grid_steps
    distill(args.teacher, args.out, train_overrides(args), data=args.data, student=student,
            progress=not args.no_progress)  # fmt: skip
    return 0
