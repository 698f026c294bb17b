"""`tilde-policy train --data demos.zarr --out runs/dp --policy dp [--steps N | --epochs N] [--resume DIR]`:
train a policy on a replay buffer, or resume a run exactly (thin over tilde_policy.train_jobs)."""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from typing import Any

from tilde_policy.cli.common import CliError, Subparsers, add_command, add_train_args, train_overrides
from tilde_policy.config.configuration_data import DataConfig
from tilde_policy.config.configuration_models import POLICY_CONFIGS
from tilde_policy.train_jobs import resume_training, train_config, train_on_buffer
from tilde_sdk.dataset import ReplayBuffer


def register(sub: Subparsers) -> None:
    t = add_command(sub, "train", _train, "train a policy on a replay buffer")
    t.add_argument("--data", required=True, help="zarr replay buffer")
    t.add_argument("--out", required=True, help="run directory (checkpoints/, metrics.jsonl, config.json)")
    # "cp" is distilled from a trained "dp" (tilde-policy distill), never trained from scratch.
    t.add_argument("--policy", choices=sorted(k for k in POLICY_CONFIGS if k != "cp"), default="dp")
    t.add_argument("--resume", default=None, help="checkpoint dir (or a run dir: its latest) to resume exactly")
    t.add_argument("--cameras", nargs="*", default=None, help="camera names (default: all in the buffer)")
    t.add_argument("--image-size", type=int, nargs=2, default=None, metavar=("H", "W"))
    t.add_argument("--horizon", type=int, default=None)
    t.add_argument("--n-obs-steps", type=int, default=None)
    t.add_argument("--n-action-steps", type=int, default=None)
    t.add_argument("--downsample", type=int, default=None)
    t.add_argument("--val-fraction", type=float, default=None)
    t.add_argument("--model-opt", action="append", default=[], metavar="KEY=VALUE", help="policy config field")
    add_train_args(t)


def _parse_value(text: str) -> Any:
    try:
        value = json.loads(text)
    except json.JSONDecodeError:
        return text
    return tuple(value) if isinstance(value, list) else value


def _model_overrides(items: Sequence[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise CliError(f"--model-opt expects KEY=VALUE, got {item!r}")
        out[key] = _parse_value(value)
    return out


def _train(args: argparse.Namespace) -> int:
    progress = not args.no_progress
    if args.resume is not None:
        resume_training(args.resume, args.data, args.out, train_overrides(args), progress=progress)
        return 0
    cls = POLICY_CONFIGS[args.policy]
    defaults = cls()
    cameras = tuple(args.cameras) if args.cameras is not None else tuple(ReplayBuffer(args.data).cameras)
    shared = {
        "cameras": cameras,
        "image_size": tuple(args.image_size) if args.image_size else defaults.image_size,
        "horizon": args.horizon or defaults.horizon,
        "n_obs_steps": args.n_obs_steps or defaults.n_obs_steps,
        "n_action_steps": args.n_action_steps or defaults.n_action_steps,
    }
    policy_cfg = cls(**{**shared, **_model_overrides(args.model_opt)})
    data_kw: dict[str, Any] = {k: getattr(policy_cfg, k) for k in shared}
    if args.downsample is not None:
        data_kw["downsample"] = args.downsample
    if args.val_fraction is not None:
        data_kw["val_fraction"] = args.val_fraction
    data_cfg = DataConfig(path=args.data, **data_kw)
    cfg = train_config(None, train_overrides(args), args.out)
    train_on_buffer(args.policy, policy_cfg, data_cfg, cfg, progress=progress)
    return 0
