"""The marker-reach experiment (issue #6, test 3) at larger sizes than CI runs, with its figures.

Records scripted demos on the virtual DeltaHand (real time), trains the compact DP with and without
the camera, and evaluates both closed-loop through the policy runner on unseen markers; prints the
success rates, fingertip errors, inference latency and where the time went.

    .venv/bin/python bench/policy_vision.py [--demos 48] [--dp-steps 1000] [--eval 30] [--out DIR]
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

import torch

# The experiment is test support (policy/tests/support/), not part of the installed package.
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "policy" / "tests"))

from support.marker_experiment import ExperimentSizes, run_experiment


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--demos", type=int, default=48)
    ap.add_argument("--dp-steps", type=int, default=1000)
    ap.add_argument("--state-only-steps", type=int, default=500)
    ap.add_argument("--eval", type=int, default=30, help="closed-loop episodes of each policy")
    ap.add_argument("--seed", type=int, default=0, help="demo seed (evaluation: seed + 1000)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", type=Path, default=None, help="keep the recordings and runs here")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    sizes = ExperimentSizes(
        n_demos=args.demos,
        dp_steps=args.dp_steps,
        state_only_steps=args.state_only_steps,
        n_eval=args.eval,
        n_eval_state_only=args.eval,
        demo_seed=args.seed,
        eval_seed=args.seed + 1000,
    )
    work = args.out if args.out is not None else Path(tempfile.mkdtemp(prefix="policy_vision-"))
    if args.out is not None:
        shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True, exist_ok=True)
    try:
        report = run_experiment(work, sizes)
    finally:
        if args.out is None:
            shutil.rmtree(work, ignore_errors=True)
    print("\n".join(report.lines()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
