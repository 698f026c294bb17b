"""What the learning stack learns: the diffusion policy with the camera, each task's recipe (the
configuration measured best, tilde_policy.config.configuration_recipes: the suite's 40 demonstrations and
DemoConfig, with the task's expert, frames, crop and, for Cap Twist, the scene reader its encoder starts
from), trained here and scored on the task's 20 unseen resets, no boards. Demonstrations are cached (recorded once per
task, seed and code version, under build/bench-learning); the training and the score never are.

Prints, per task:
  BENCH learning.<task>.dp_camera_success <percent> percent
  BENCH learning.<task>.train_s <seconds> s   (the scene reader's training included, where the recipe has one)
  BENCH learning.<task>.wall_s <seconds> s   (demonstrations, training and scoring)

  MUJOCO_GL=egl .venv/bin/python bench/learning.py [--tasks block_slide cap_twist shape_insert] [--seed 0]

One training seed: a figure within about +-15 points of the pooled rate over seeds (20 episodes).
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from tilde_policy.config.configuration_recipes import RECIPES
from tilde_policy.evaluation.suite import Arm, SuiteConfig, demos, train_and_score, with_recipe
from tilde_sdk.paths import REPO_ROOT

TASKS = ("block_slide", "cap_twist", "shape_insert")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", nargs="+", default=list(TASKS), choices=TASKS)
    ap.add_argument("--seed", type=int, default=0, help="demonstration and training seed")
    ap.add_argument("--out", type=Path, default=REPO_ROOT / "build" / "bench-learning")
    a = ap.parse_args()
    for task in a.tasks:
        t0 = time.perf_counter()
        cfg = with_recipe(SuiteConfig(out=a.out, reuse=False), RECIPES[task])
        data = demos(cfg, cfg.n_demos, seed=a.seed)
        run = a.out / task / f"dp_camera_s{a.seed}"
        run.mkdir(parents=True, exist_ok=True)
        _, s = train_and_score(Arm("dp", camera=True), data, cfg.n_demos, cfg, a.seed, run)
        print(f"BENCH learning.{task}.dp_camera_success {100.0 * s.rate:.0f} percent", flush=True)
        print(f"BENCH learning.{task}.train_s {s.train_s:.0f} s", flush=True)
        print(f"BENCH learning.{task}.wall_s {time.perf_counter() - t0:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
