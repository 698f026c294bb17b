"""The main job in the simulated world: a task from scripted demonstrations to a closed-loop policy.

1. bring up the virtual rig (the real TeleHand image in simavr, twin UART, virtual DeltaHand) and the
   MuJoCo world, which follows the DeltaHand's measured joints in a background thread (50 Hz);
2. record N demonstrations: the task's scripted expert (tilde_sdk.world.tasks) moves the TeleHand's
   sliders, twin mode carries the motion to the DeltaHand, the recorder takes sliders, targets, joint
   states and the world's in-hand camera; each episode resets the world with its own seed and ends
   once the expert is done and home (`done_hold_s`), as an operator presses "next";
3. build the dataset (zarr replay buffer, 20 Hz, small images) and train a compact diffusion policy;
4. evaluate K closed-loop episodes through the policy runner (the virtual DeltaHand alone, POSITION
   mode), each until `eval_time_s` or done (the block in the goal, the hand home), success by the
   task's check at the end of each episode (`world.task.success()`);
5. print the success rate; write plots and an mp4 of a few evaluation episodes to the output folder.

`--task` (default block_slide) takes the task's recipe (tilde_policy.config.configuration_recipes: its
expert, frames, crop and episode lengths; Shape Insert records the one-mode expert), or a registry
task with the main configuration. This is the command line only; the stages are the library
tilde_policy.pipeline (run.py chains them).

    python -m tilde_policy.world_demo [--demos 50] [--train-steps 3000] [--eval 30] [--out build/world_demo]
    python -m tilde_policy.world_demo --task shape_insert [--demos 40]   # make demo TASK=shape_insert
    python -m tilde_policy.world_demo --checkpoint CKPT --out build/world_eval   # stage 4 alone
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

from rich.console import Console

from tilde_policy.config.configuration_pipeline import DemoConfig
from tilde_policy.config.configuration_recipes import RECIPES
from tilde_policy.pipeline.run import evaluate_checkpoint, run_demo
from tilde_sdk.paths import REPO_ROOT
from tilde_sdk.world.tasks.registry import TASK_SPECS


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    d = DemoConfig()
    ap.add_argument("--task", choices=sorted(set(RECIPES) | set(TASK_SPECS)), default="block_slide")
    ap.add_argument("--demos", type=int, default=d.n_demos)
    ap.add_argument("--train-steps", type=int, default=d.train_steps)
    ap.add_argument("--eval", type=int, default=d.n_eval)
    ap.add_argument("--episode-time", type=float, default=None, help="s (default: the recipe's or 6)")
    ap.add_argument("--eval-time", type=float, default=None, help="s (default: the recipe's or 10)")
    ap.add_argument("--near-start-p", type=float, default=d.near_start_p, help="share of demos begun near the goal")
    ap.add_argument("--seed", type=int, default=d.seed)
    ap.add_argument("--out", type=Path, default=REPO_ROOT / "build" / "world_demo")
    ap.add_argument("--checkpoint", type=Path, help="only evaluate this trained checkpoint (stage 4 and figures)")
    a = ap.parse_args(argv)
    cfg = RECIPES[a.task].demo_config(d) if a.task in RECIPES else replace(d, task=a.task)
    cfg = replace(
        cfg,
        n_demos=a.demos,
        train_steps=a.train_steps,
        n_eval=a.eval,
        episode_time_s=cfg.episode_time_s if a.episode_time is None else a.episode_time,
        eval_time_s=cfg.eval_time_s if a.eval_time is None else a.eval_time,
        near_start_p=a.near_start_p,
        seed=a.seed,
    )
    con = Console(highlight=False, width=None if sys.stdout.isatty() else 120)
    res = evaluate_checkpoint(a.checkpoint, a.out, cfg, con) if a.checkpoint else run_demo(a.out, cfg, con)
    return 0 if res.evaluation else 1


if __name__ == "__main__":
    sys.exit(main())
