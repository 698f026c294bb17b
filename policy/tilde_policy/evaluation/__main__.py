"""`python -m tilde_policy.evaluation STUDY [...]`: run one study of the evaluation suite (suite.py)."""

from __future__ import annotations

import argparse
import ast
import shlex
import sys
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

from tilde_policy.config.configuration_pipeline import DemoConfig
from tilde_policy.config.configuration_recipes import RECIPES
from tilde_policy.evaluation.suite import STUDIES, SuiteConfig, run, with_recipe
from tilde_sdk.world.tasks.registry import TASK_SPECS


def demo_overrides(items: list[str]) -> dict[str, Any]:
    """["num_keypoints=32", "down_dims=64,128,256"] -> DemoConfig fields, values read as Python
    literals (a comma list is a tuple); an unknown field or a value of another type is an error."""
    known = {f.name: getattr(DemoConfig(), f.name) for f in fields(DemoConfig)}
    out: dict[str, Any] = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or name not in known:
            raise SystemExit(f"--set {item!r}: want FIELD=VALUE with FIELD one of DemoConfig's: {', '.join(known)}")
        try:
            value = ast.literal_eval(text)
        except (ValueError, SyntaxError):
            value = text
        value = tuple(value) if isinstance(value, list) else value
        default = known[name]
        ok = (
            isinstance(value, type(default))
            or (isinstance(default, float) and isinstance(value, int))
            or (default is None and isinstance(value, (int, float)))
        )
        if not ok or isinstance(value, bool) != isinstance(default, bool):
            raise SystemExit(f"--set {item!r}: {name} takes a {type(default).__name__} like {default!r}")
        out[name] = value
    return out


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(prog="python -m tilde_policy.evaluation", description=__doc__)
    ap.add_argument("study", choices=[*STUDIES, "all"])
    base = SuiteConfig()
    ap.add_argument("--task", choices=list(TASK_SPECS), default=base.task, help="the world task")
    ap.add_argument(
        "--recipe",
        action="store_true",
        help="the task's configuration measured best (configuration_recipes.py), not the main one",
    )
    ap.add_argument("--frames", type=int, nargs=2, metavar=("H", "W"), help="stored frames (default 48 64)")
    ap.add_argument("--crop", type=int, nargs=2, metavar=("H", "W"), help="the encoder's centre crop (default: frames)")
    ap.add_argument("--set", nargs="+", default=[], metavar="FIELD=VALUE", help="DemoConfig fields (training)")
    ap.add_argument("--demos", type=int, default=base.n_demos, help="demonstrations (ablation, robustness, dagger)")
    ap.add_argument("--eval", type=int, default=base.n_eval, help="evaluation episodes per policy")
    ap.add_argument("--train-steps", type=int, default=base.train.train_steps)
    ap.add_argument("--seeds", type=int, default=None, help="training seeds (ablation 1, efficiency 5, seeds 2)")
    ap.add_argument("--sizes", type=int, nargs="+", default=None, help="efficiency: numbers of demonstrations")
    ap.add_argument("--exec", type=int, nargs="+", default=[], help="seeds: also score these steps per chunk")
    ap.add_argument("--out", type=Path, default=base.out, help="data, runs and <study>.json")
    ap.add_argument("--results", type=Path, default=base.results, help="the markdown the tables go into")
    ap.add_argument(
        "--fresh", action="store_true", help="train every arm again (default: reuse arms trained by the same code)"
    )
    a = ap.parse_args(argv)
    cfg = replace(base, task=a.task)
    if a.recipe:
        if a.task not in RECIPES:
            raise SystemExit(f"--recipe: no recipe for {a.task}; recipes: {', '.join(RECIPES)}")
        cfg = with_recipe(cfg, RECIPES[a.task])
    train = replace(cfg.train, train_steps=a.train_steps, **demo_overrides(a.set))
    frames = tuple(a.frames) if a.frames is not None else cfg.direct.image_size
    crop = tuple(a.crop) if a.crop is not None else frames if a.frames is not None else train.image_size
    if crop[0] > frames[0] or crop[1] > frames[1]:
        raise SystemExit(f"--crop {crop} does not fit in the frames {frames}")
    direct = replace(cfg.direct, image_size=frames)
    train = replace(train, image_size=crop, frame_size=frames)
    cfg = replace(
        cfg,
        n_demos=a.demos,
        n_eval=a.eval,
        train=train,
        direct=direct,
        out=a.out,
        results=a.results,
        reuse=not a.fresh,
    )
    command = "python -m tilde_policy.evaluation " + shlex.join(argv)
    for study in STUDIES if a.study == "all" else [a.study]:
        kw: dict[str, object] = {}
        if a.seeds is not None and study in ("ablation", "efficiency", "seeds"):
            kw["seeds"] = tuple(range(a.seeds))
        if a.sizes is not None and study == "efficiency":
            kw["sizes"] = tuple(a.sizes)
        if study == "seeds":
            kw["executed"] = tuple(a.exec)
        run(study, cfg, command, **kw)
    return 0


if __name__ == "__main__":
    sys.exit(main())
