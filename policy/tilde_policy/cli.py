"""``tilde-policy``: train a policy on a replay buffer, or fine-tune one on demos plus corrections.

    tilde-policy train --data demos.zarr --out runs/dp --policy dp [--steps N | --epochs N] [--resume DIR]
    tilde-policy finetune --from runs/dp --data demos.zarr corrections.zarr --out runs/dp-ft --steps N
    tilde-policy run --checkpoint runs/dp --deltahand deltahand --camera in_hand=SPEC [--duration S]
    tilde-policy dagger --checkpoint runs/dp --deltahand SPEC --telehand SPEC --camera in_hand=SPEC --out corrections

Runs under ``torchrun --nproc_per_node=N -m tilde_policy.cli train ...`` unchanged (see docs/policy.md).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch
from torch.utils.data import ConcatDataset, Dataset

from tilde_policy.checkpoint import (
    config_from_dict,
    load_config,
    load_normalizer_state,
    load_weights,
    resolve_checkpoint,
)
from tilde_policy.cli_run import add_run_parser, cmd_run
from tilde_policy.config.configuration_data import DataConfig
from tilde_policy.config.configuration_models import POLICY_CONFIGS
from tilde_policy.config.configuration_train import TrainConfig
from tilde_policy.dagger.cli import add_dagger_parser, cmd_dagger
from tilde_policy.data import Normalizer, SequenceDataset, make_datasets, split_episodes
from tilde_policy.models import make_policy
from tilde_policy.train import seed_everything, train
from tilde_sdk.dataset import ReplayBuffer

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
            raise SystemExit(f"--model-opt expects KEY=VALUE, got {item!r}")
        out[key] = _parse_value(value)
    return out


def _add_train_args(p: argparse.ArgumentParser) -> None:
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
    g.add_argument("--no-progress", action="store_true", help="no progress bar (metrics.jsonl is still written)")
    g.add_argument("--threads", type=int, default=None, help="torch.set_num_threads")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="tilde-policy", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)

    t = sub.add_parser("train", help="train a policy on a replay buffer")
    t.add_argument("--data", required=True, help="zarr replay buffer")
    t.add_argument("--out", required=True, help="run directory (checkpoints/, metrics.jsonl, config.json)")
    t.add_argument("--policy", choices=sorted(POLICY_CONFIGS), default="dp")
    t.add_argument("--resume", default=None, help="checkpoint dir (or a run dir: its latest) to resume exactly")
    t.add_argument("--cameras", nargs="*", default=None, help="camera names (default: all in the buffer)")
    t.add_argument("--image-size", type=int, nargs=2, default=None, metavar=("H", "W"))
    t.add_argument("--horizon", type=int, default=None)
    t.add_argument("--n-obs-steps", type=int, default=None)
    t.add_argument("--n-action-steps", type=int, default=None)
    t.add_argument("--downsample", type=int, default=None)
    t.add_argument("--val-fraction", type=float, default=None)
    t.add_argument("--model-opt", action="append", default=[], metavar="KEY=VALUE", help="policy config field")
    _add_train_args(t)

    f = sub.add_parser("finetune", help="continue from a checkpoint on demos plus corrections")
    f.add_argument("--from", dest="from_ckpt", required=True, help="checkpoint dir (or a run dir: its latest)")
    f.add_argument("--data", nargs="+", required=True, help="replay buffers (demos, corrections, ...)")
    f.add_argument("--out", required=True)
    f.add_argument("--raw-weights", action="store_true", help="start from the raw weights, not the EMA ones")
    _add_train_args(f)
    add_run_parser(sub)
    add_dagger_parser(sub)
    return parser


def _train_config(args: argparse.Namespace, base: dict[str, Any] | None) -> TrainConfig:
    values: dict[str, Any] = dict(base or {})
    given = {name: getattr(args, name) for name in _TRAIN_FLAGS if getattr(args, name) is not None}
    if "steps" in given or "epochs" in given:
        values.pop("steps", None)
        values.pop("epochs", None)
    values.update(given)
    if args.betas is not None:
        values["betas"] = tuple(args.betas)
    if args.no_ema:
        values["ema"] = False
    values["out_dir"] = str(args.out)
    if "steps" not in values and "epochs" not in values:
        values["steps"] = 100_000
    return TrainConfig.from_dict(values)


def _policy_from_checkpoint(ckpt: Path) -> tuple[str, Any, DataConfig, dict[str, Any]]:
    raw = load_config(ckpt)
    policy_type = raw["policy_type"]
    if policy_type not in POLICY_CONFIGS:
        raise SystemExit(f"{ckpt}: unknown policy_type {policy_type!r}")
    policy_cfg = config_from_dict(POLICY_CONFIGS[policy_type], raw["policy"])
    return policy_type, policy_cfg, DataConfig.from_dict(raw["data"]), raw["train"]


def _cmd_train(args: argparse.Namespace) -> int:
    if args.resume is not None:
        ckpt = resolve_checkpoint(args.resume)
        policy_type, policy_cfg, data_cfg, train_raw = _policy_from_checkpoint(ckpt)
        if Path(data_cfg.path).resolve() != Path(args.data).resolve():
            data_cfg = dataclasses.replace(data_cfg, path=args.data)
        cfg = _train_config(args, train_raw)
    else:
        ckpt = None
        policy_type = args.policy
        cls = POLICY_CONFIGS[policy_type]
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
        cfg = _train_config(args, None)
    seed_everything(cfg.seed)
    train_ds, val_ds, normalizer = make_datasets(data_cfg)
    policy = make_policy(policy_cfg)
    train(
        policy,
        train_ds,
        cfg,
        val_ds=val_ds,
        normalizer=normalizer,
        data_config=data_cfg,
        policy_type=policy_type,
        resume_from=ckpt,
        progress=not args.no_progress,
    )
    return 0


def _cmd_finetune(args: argparse.Namespace) -> int:
    ckpt = resolve_checkpoint(args.from_ckpt)
    policy_type, policy_cfg, data_cfg, train_raw = _policy_from_checkpoint(ckpt)
    cfg = _train_config(args, train_raw)
    seed_everything(cfg.seed)
    state = load_normalizer_state(ckpt)
    if state is None:
        raise SystemExit(f"{ckpt}: no normalizer.safetensors; cannot fine-tune in the same action space")
    normalizer = Normalizer.from_state_dict(state)  # keep the checkpoint's action/state scaling
    train_parts: list[Dataset[Any]] = []
    val_parts: list[Dataset[Any]] = []
    for path in args.data:
        dcfg = dataclasses.replace(data_cfg, path=path, val_episodes=None)
        rb = ReplayBuffer(path)
        train_eps, val_eps = split_episodes(rb.n_episodes, dcfg.val_fraction, dcfg.seed, None)
        train_parts.append(SequenceDataset(dcfg, train_eps, normalizer, train=True, buffer=rb))
        if val_eps:
            val_parts.append(SequenceDataset(dcfg, val_eps, normalizer, train=False, buffer=rb))
    policy = make_policy(policy_cfg)
    policy.load_state_dict(load_weights(ckpt, ema=not args.raw_weights))
    train(
        policy,
        ConcatDataset(train_parts),
        cfg,
        val_ds=ConcatDataset(val_parts) if val_parts else None,
        normalizer=normalizer,
        data_config=dataclasses.replace(data_cfg, path=args.data[0]),
        policy_type=policy_type,
        progress=not args.no_progress,
    )
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if getattr(args, "threads", None) is not None:
        torch.set_num_threads(args.threads)
    if args.command == "run":
        return cmd_run(args)
    if args.command == "dagger":
        return cmd_dagger(args)
    if args.command == "train":
        return _cmd_train(args)
    return _cmd_finetune(args)


if __name__ == "__main__":
    raise SystemExit(main())
