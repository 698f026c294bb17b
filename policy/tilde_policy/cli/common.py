"""What the commands share: the usage error, the subparser type, the training flags (train, finetune)
and the policy, runner and camera flags (run, dagger)."""

from __future__ import annotations

import argparse
import contextlib
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from tilde_policy.config.configuration_runner import RunnerConfig
from tilde_policy.models.compile import compile_for_inference
from tilde_policy.runner import LoadedPolicy, load_policy, set_action_steps, warm_up
from tilde_sdk.camera import Camera, open_camera
from tilde_sdk.clients.deltahand import DeltaHand
from tilde_sdk.sim.hand_camera import hand_camera

if TYPE_CHECKING:
    Subparsers = argparse._SubParsersAction[argparse.ArgumentParser]
else:
    Subparsers = argparse._SubParsersAction  # not subscriptable at run time

Handler = Callable[[argparse.Namespace], int]


class CliError(Exception):
    """A command cannot go on as asked (bad flags, a missing camera): its message, exit code 1."""


def add_command(sub: Subparsers, name: str, handler: Handler, help: str) -> argparse.ArgumentParser:
    p = sub.add_parser(name, help=help)
    p.set_defaults(handler=handler)
    return p


# ---- training (train, finetune) --------------------------------------------------------------------
# CLI flag -> TrainConfig field; None defaults mean "not given" (TrainConfig / the checkpoint decides).
_TRAIN_FLAGS = (
    "steps",
    "epochs",
    "batch_size",
    "lr",
    "weight_decay",
    "warmup_steps",
    "seed",
    "val_every",
    "checkpoint_every",
    "device",
    "num_workers",
    "log_every",
)


def add_train_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("training (defaults: TrainConfig, i.e. Diffusion Policy's recipe)")
    steps = g.add_mutually_exclusive_group()
    steps.add_argument("--steps", type=int, default=None, help="optimiser steps")
    steps.add_argument("--epochs", type=int, default=None, help="passes over the training windows")
    g.add_argument("--batch-size", type=int, default=None)
    g.add_argument("--lr", type=float, default=None)
    g.add_argument("--betas", type=float, nargs=2, default=None)
    g.add_argument("--weight-decay", type=float, default=None)
    g.add_argument("--warmup-steps", type=int, default=None)
    g.add_argument("--seed", type=int, default=None)
    g.add_argument("--val-every", type=int, default=None)
    g.add_argument("--checkpoint-every", type=int, default=None)
    g.add_argument("--device", choices=("cpu", "cuda"), default=None)
    g.add_argument("--num-workers", type=int, default=None)
    g.add_argument("--log-every", type=int, default=None)
    g.add_argument("--no-ema", action="store_true", help="train without the EMA copy of the weights")
    g.add_argument("--fast", action="store_true", help="fused AdamW, foreach EMA, bf16 autocast where native")
    g.add_argument("--no-progress", action="store_true", help="no progress bar (metrics.jsonl is still written)")
    g.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: one per free core)")


def train_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """The TrainConfig fields the flags give (tilde_policy.train_jobs.train_config puts them on top)."""
    given: dict[str, Any] = {name: getattr(args, name) for name in _TRAIN_FLAGS if getattr(args, name) is not None}
    if args.betas is not None:
        given["betas"] = tuple(args.betas)
    if args.no_ema:
        given["ema"] = False
    if args.fast:
        given["fast"] = True
    # --threads fixes the count; without it, the cores other work leaves free (tilde_policy.threads).
    given["cpu_threads"] = args.threads if args.threads is not None else "auto"
    return given


# ---- the policy on the hand (run, dagger) ------------------------------------------------------------
def add_policy_args(p: argparse.ArgumentParser) -> None:
    """The checkpoint, the DeltaHand it drives and its cameras, shared by `run` and `dagger`."""
    p.add_argument("--checkpoint", required=True, help="checkpoint or run directory (its latest checkpoint)")
    p.add_argument(
        "--deltahand", default="deltahand", help="board spec (path, serial:SN, deltahand, virtual:deltahand)"
    )
    p.add_argument("--camera", action="append", default=[], metavar="NAME=SPEC", help="one per camera the policy uses")


def add_runner_args(p: argparse.ArgumentParser, log_help: str) -> None:
    """The policy and runner flags, shared by `run` and `dagger`."""
    p.add_argument("--control-hz", type=float, default=50.0)
    p.add_argument(
        "--ddim-steps",
        type=int,
        default=None,
        help="DDIM steps (diffusion policies); passes per chunk (distilled ones)",
    )
    p.add_argument(
        "--n-action-steps",
        type=int,
        default=None,
        help="steps of each chunk executed before the next (replanning; default: as trained)",
    )
    p.add_argument(
        "--compile",
        action="store_true",
        help="torch.compile the policy for inference first (minutes once, then faster)",
    )
    p.add_argument("--max-state-age", type=float, default=0.25, help="s; an older JOINT_STATE stops the hand")
    p.add_argument("--max-frame-age", type=float, default=0.5, help="s; an older camera frame stops the hand")
    p.add_argument("--raw-weights", action="store_true", help="the raw weights, not the EMA ones")
    p.add_argument("--device", default="cpu")
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: one per free core)")
    p.add_argument("--log", default=None, help=log_help)


def runner_config(args: argparse.Namespace) -> RunnerConfig:
    return RunnerConfig(
        control_hz=args.control_hz,
        max_state_age_s=args.max_state_age,
        max_frame_age_s=args.max_frame_age,
        num_inference_steps=args.ddim_steps,
        device=args.device,
        log_path=args.log,
        cpu_threads=args.threads if args.threads is not None else "auto",
    )


def parse_camera_specs(specs: Sequence[str]) -> dict[str, str]:
    """["in_hand=0", ...] -> {"in_hand": "0"}; a bare SPEC names the camera "in_hand"."""
    out: dict[str, str] = {}
    for s in specs:
        name, sep, spec = s.partition("=")
        if not sep:
            name, spec = "in_hand", s
        if not name or not spec:
            raise CliError(f"--camera: expected NAME=SPEC, got {s!r}")
        if name in out:
            raise CliError(f"--camera: {name!r} given twice")
        out[name] = spec
    return out


def load_policy_and_cameras(args: argparse.Namespace) -> tuple[LoadedPolicy, dict[str, str]]:
    """The `--checkpoint` policy (EMA weights unless `--raw-weights`, on `--device`) and the `--camera`
    specs, checked to name every camera the policy was trained with."""
    lp = load_policy(args.checkpoint, ema=not args.raw_weights, device=args.device)
    try:
        set_action_steps(lp, getattr(args, "n_action_steps", None))
    except ValueError as e:
        raise CliError(f"--n-action-steps: {e}") from None
    specs = parse_camera_specs(args.camera)
    missing = [c for c in lp.cameras if c not in specs]
    if missing:
        raise CliError(f"the policy uses cameras {list(lp.cameras)}: give --camera for {missing}")
    if getattr(args, "compile", False):
        compile_for_inference(lp.policy)
        warm_up(lp)  # compiles here, before the hand moves, not inside the first chunk's timeout
    return lp, specs


def open_cameras(specs: dict[str, str], hand: DeltaHand, fps: float | None = None) -> dict[str, Camera]:
    """The cameras, not started. `virtual` draws the hand's fingertips by FK (the virtual rig's camera)."""
    return {
        name: hand_camera(hand, fps=fps or 30.0, name=name)
        if spec == "virtual"
        else open_camera(spec, name=name, fps=fps)
        for name, spec in specs.items()
    }


def start_policy_cameras(
    stack: contextlib.ExitStack, lp: LoadedPolicy, specs: dict[str, str], hand: DeltaHand
) -> dict[str, Camera]:
    """The policy's cameras opened and started on `stack`, each with its first frame in."""
    cams = open_cameras({c: specs[c] for c in lp.cameras}, hand)
    for cam in cams.values():
        stack.enter_context(cam)
        cam.wait_first(10.0)
    return cams
