"""`python -m tilde_policy.evaluation STUDY [...]`: run one study of the evaluation suite (suite.py)."""

from __future__ import annotations

import argparse
import shlex
import sys
from dataclasses import replace
from pathlib import Path

from tilde_policy.evaluation.suite import STUDIES, SuiteConfig, run
from tilde_sdk.world.tasks.registry import TASK_SPECS


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(prog="python -m tilde_policy.evaluation", description=__doc__)
    ap.add_argument("study", choices=[*STUDIES, "all"])
    base = SuiteConfig()
    ap.add_argument("--task", choices=list(TASK_SPECS), default=base.task, help="the world task")
    ap.add_argument("--demos", type=int, default=base.n_demos, help="demonstrations (ablation, robustness, dagger)")
    ap.add_argument("--eval", type=int, default=base.n_eval, help="evaluation episodes per policy")
    ap.add_argument("--train-steps", type=int, default=base.train.train_steps)
    ap.add_argument("--seeds", type=int, default=None, help="training seeds (ablation 1, efficiency 5)")
    ap.add_argument("--sizes", type=int, nargs="+", default=None, help="efficiency: numbers of demonstrations")
    ap.add_argument("--out", type=Path, default=base.out, help="data, runs and <study>.json")
    ap.add_argument("--results", type=Path, default=base.results, help="the markdown the tables go into")
    ap.add_argument(
        "--fresh", action="store_true", help="train every arm again (default: reuse arms trained by the same code)"
    )
    a = ap.parse_args(argv)
    train = replace(base.train, train_steps=a.train_steps)
    cfg = replace(
        base, task=a.task, n_demos=a.demos, n_eval=a.eval, train=train, out=a.out, results=a.results, reuse=not a.fresh
    )
    command = "python -m tilde_policy.evaluation " + shlex.join(argv)
    for study in STUDIES if a.study == "all" else [a.study]:
        kw: dict[str, object] = {}
        if a.seeds is not None and study in ("ablation", "efficiency"):
            kw["seeds"] = tuple(range(a.seeds))
        if a.sizes is not None and study == "efficiency":
            kw["sizes"] = tuple(a.sizes)
        run(study, cfg, command, **kw)
    return 0


if __name__ == "__main__":
    sys.exit(main())
