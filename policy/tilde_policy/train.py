"""The training loop: AdamW, cosine-with-warmup LR, EMA weights, validation, checkpoints, resume, DDP.

Runs unchanged under ``torchrun``: when RANK / WORLD_SIZE / LOCAL_RANK are set the process group
is initialised (gloo on CPU, nccl on CUDA), the loss module is wrapped in DistributedDataParallel
(every rank starts from rank 0's weights; gradients are averaged over ranks), every rank reads its
own DistributedSampler shard and only rank 0 writes checkpoints and logs.

N ranks with batch B train like one process with batch N*B: the shards of a global batch are
exactly the samples of the one-process batch (same (seed, epoch) permutation), each sample's
augmentation is drawn from torch's generator seeded by (seed, epoch, sample index), not from the
stream of whichever rank reads it, and the mean of the ranks' mean losses is the mean over the
global batch. What stays per rank is the randomness a policy draws inside ``compute_loss``
(diffusion noise and timesteps), seeded by (seed + rank), and the order of float reductions
(policy/tests/test_ddp.py). This holds when the number of training windows is a multiple of N;
otherwise DistributedSampler repeats a few samples at the end of each epoch so every rank gets as many.

Exact resume: the sampler order is a pure function of (seed, epoch), a resumed run skips the
batches already consumed in its epoch, and the global RNG states are restored from the checkpoint,
so N steps + checkpoint + M resumed steps gives bitwise the weights of N+M straight steps
(single process, with or without DataLoader workers). A checkpoint resumes under another layout
(ranks x batch) with the same global batch: the same samples follow; ranks other than 0 re-seed
their ``compute_loss`` stream.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import random
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, cast

import numpy as np
import torch
import torch.distributed as dist
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from torch import nn
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader, Dataset, DistributedSampler, Sampler

from tilde_policy.checkpoint import (
    StateDictLike,
    TrainerState,
    checkpoint_dir_for,
    config_to_dict,
    load_checkpoint,
    resolve_checkpoint,
    save_checkpoint,
)
from tilde_policy.config.configuration_data import DataConfig
from tilde_policy.config.configuration_models import POLICY_CONFIGS
from tilde_policy.config.configuration_train import TrainConfig
from tilde_policy.data.dataset import dataset_meta
from tilde_policy.models.ema import EMAModel
from tilde_policy.threads import apply_cpu_threads

Batch = dict[str, Any]


class TrainablePolicy(Protocol):
    """What the loop needs from a policy (every `make_policy` product provides it)."""

    def compute_loss(self, batch: Batch) -> torch.Tensor: ...


# ------------------------------------------------------------------------------------------- schedule


def cosine_with_warmup(step: int, warmup_steps: int, total_steps: int) -> float:
    """LR multiplier: linear 0 -> 1 over `warmup_steps`, then half a cosine 1 -> 0 at `total_steps`."""
    if step < warmup_steps:
        return step / max(1, warmup_steps)
    progress = (step - warmup_steps) / max(1, total_steps - warmup_steps)
    return max(0.0, 0.5 * (1.0 + math.cos(math.pi * min(1.0, progress))))


def make_scheduler(
    optimizer: torch.optim.Optimizer, warmup_steps: int, total_steps: int
) -> torch.optim.lr_scheduler.LambdaLR:
    fn = functools.partial(cosine_with_warmup, warmup_steps=warmup_steps, total_steps=total_steps)
    return torch.optim.lr_scheduler.LambdaLR(optimizer, fn)


def make_optimizer(model: nn.Module, cfg: TrainConfig) -> torch.optim.AdamW:
    params = [p for p in model.parameters() if p.requires_grad]
    kernel: dict[str, Any] = {"fused": True} if cfg.fast else {}
    return torch.optim.AdamW(params, lr=cfg.lr, betas=cfg.betas, weight_decay=cfg.weight_decay, **kernel)


def to_channels_last(module: nn.Module) -> None:
    """Every 4-d weight (the image encoder's convolutions) in channels-last layout, in place: oneDNN
    then runs the convolutions without reordering each activation (the fast path)."""
    with torch.no_grad():
        for p in module.parameters():
            if p.dim() == 4:
                p.data = p.data.contiguous(memory_format=torch.channels_last)


def _state_like_params(optimizer: torch.optim.Optimizer) -> None:
    """Each per-parameter state tensor in its parameter's memory layout: a checkpoint stores them
    plain, and the fused AdamW kernel reads state and weights element by element in memory order."""
    for group in optimizer.param_groups:
        for p in group["params"]:
            for key, value in optimizer.state.get(p, {}).items():
                if isinstance(value, torch.Tensor) and value.shape == p.shape:
                    optimizer.state[p][key] = torch.empty_like(p, dtype=value.dtype).copy_(value)


def full_batches(indices: Sequence[int], batch_size: int) -> list[int]:
    """`indices` filled up to whole batches with its own first entries (the fast path: every step
    the same batch size, which channels-last needs on CPU; the number of steps per epoch is the same)."""
    out = list(indices)
    short = -len(out) % batch_size
    while short and out:
        out += out[: min(short, len(indices))]
        short = -len(out) % batch_size
    return out


# ---------------------------------------------------------------------------------------- distributed


@dataclass(frozen=True)
class DistInfo:
    rank: int = 0
    world_size: int = 1
    local_rank: int = 0
    enabled: bool = False

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def dist_info_from_env(env: Mapping[str, str] | None = None) -> DistInfo:
    env = os.environ if env is None else env
    if "RANK" not in env or "WORLD_SIZE" not in env:
        return DistInfo()
    return DistInfo(
        rank=int(env["RANK"]),
        world_size=int(env["WORLD_SIZE"]),
        local_rank=int(env.get("LOCAL_RANK", "0")),
        enabled=True,
    )


def _setup(cfg: TrainConfig) -> tuple[DistInfo, torch.device, bool]:
    """Returns (dist info, device, whether this call initialised the process group)."""
    info = dist_info_from_env()
    if cfg.device == "cuda":
        if not torch.cuda.is_available():
            raise RuntimeError("TrainConfig.device is 'cuda' but CUDA is not available")
        device = torch.device("cuda", info.local_rank)
        torch.cuda.set_device(device)
    else:
        device = torch.device("cpu")
    created = False
    if info.enabled and not dist.is_initialized():
        dist.init_process_group(backend="nccl" if device.type == "cuda" else "gloo")
        created = True
    return info, device, created


def bf16_native(device: torch.device) -> bool:
    """Whether `device` computes bfloat16 in hardware (CUDA with bf16; a CPU with AVX-512 BF16 or AMX,
    through oneDNN); elsewhere bf16 is emulated and slower than fp32."""
    if device.type == "cuda":
        return bool(torch.cuda.is_bf16_supported())
    return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())


def fast_autocast(cfg: TrainConfig, device: torch.device) -> str | None:
    """The device type to autocast the forward to bf16 on (the fast path where bf16 is native), or None."""
    return device.type if cfg.fast and bf16_native(device) else None


class LossModule(nn.Module):
    """Routes forward() to compute_loss so DDP's gradient hooks see the call; under bf16 autocast
    on the fast path (weights, gradients, optimiser and the loss's reduction stay fp32)."""

    def __init__(self, policy: nn.Module, autocast_device: str | None = None) -> None:
        super().__init__()
        self.policy = policy
        self.autocast_device = autocast_device

    def forward(self, batch: Batch) -> torch.Tensor:
        if self.autocast_device is None:
            return cast(TrainablePolicy, self.policy).compute_loss(batch)
        with torch.autocast(self.autocast_device, dtype=torch.bfloat16):
            return cast(TrainablePolicy, self.policy).compute_loss(batch).float()


# -------------------------------------------------------------------------------------------- data


class _SkipSampler(Sampler[tuple[int, int]]):
    """(epoch, index) for a fixed index list with the first `skip` entries dropped (mid-epoch resume)."""

    def __init__(self, indices: Sequence[int], skip: int, epoch: int = 0) -> None:
        self.indices = [(epoch, int(i)) for i in list(indices)[skip:]]

    def __iter__(self) -> Iterator[tuple[int, int]]:
        return iter(self.indices)

    def __len__(self) -> int:
        return len(self.indices)


class _ShardSampler(Sampler[int]):
    """Every world_size-th index from `rank`, in order, without DistributedSampler's padding
    (validation: each sample counted once, so the loss is the one-process one)."""

    def __init__(self, n: int, rank: int, world_size: int) -> None:
        self.indices = list(range(rank, n, world_size))

    def __iter__(self) -> Iterator[int]:
        return iter(self.indices)

    def __len__(self) -> int:
        return len(self.indices)


def sample_seed(seed: int, epoch: int, index: int) -> int:
    """The seed of training sample `index`'s draws in `epoch` (a 63-bit hash of the three)."""
    digest = hashlib.blake2b(f"{seed}:{epoch}:{index}".encode(), digest_size=8).digest()
    return int.from_bytes(digest, "little") & (2**63 - 1)


class _SampleSeeded(Dataset[Batch]):
    """Item (epoch, i) is ``dataset[i]`` drawn with torch's global generator seeded by
    `sample_seed` (and put back after), so its augmentation is the same whichever rank, worker or
    batch position reads it, and the training stream (say diffusion noise) is left alone."""

    def __init__(self, dataset: Dataset[Batch], seed: int) -> None:
        self.dataset = dataset
        self.seed = seed

    def __len__(self) -> int:
        return len(cast(Sequence[Any], self.dataset))

    def __getitem__(self, key: tuple[int, int]) -> Batch:
        epoch, index = key
        with torch.random.fork_rng(devices=[]):
            # the CPU generator alone: torch.manual_seed also seeds every accelerator (~100x slower)
            torch.default_generator.manual_seed(sample_seed(self.seed, epoch, index))
            return self.dataset[index]


def _seed_worker(worker_id: int) -> None:
    seed = torch.initial_seed() % 2**32
    np.random.seed(seed)
    random.seed(seed)


def _to_device(obj: Any, device: torch.device) -> Any:
    if isinstance(obj, torch.Tensor):
        return obj.to(device, non_blocking=True)
    if isinstance(obj, dict):
        return {k: _to_device(v, device) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return type(obj)(_to_device(v, device) for v in obj)
    return obj


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


# -------------------------------------------------------------------------------------------- loop


@dataclass
class TrainResult:
    step: int
    out_dir: Path
    last_checkpoint: Path | None
    train_losses: list[tuple[int, float]] = field(default_factory=list)  # (step, mean loss over the log window)
    val_losses: list[tuple[int, float]] = field(default_factory=list)


def _policy_type(policy: nn.Module) -> str:
    name = type(getattr(policy, "config", None)).__name__
    return {cls.__name__: tag for tag, cls in POLICY_CONFIGS.items()}.get(name, "custom")


def run_config(policy: nn.Module, cfg: TrainConfig, data_config: Any, policy_type: str | None) -> dict[str, Any]:
    """The JSON ``config.json`` body: policy_type tag + policy / data / train configs."""
    pcfg = getattr(policy, "config", None)
    data = data_config.to_dict() if hasattr(data_config, "to_dict") else config_to_dict(data_config)
    out = {
        "policy_type": policy_type or _policy_type(policy),
        "policy": config_to_dict(pcfg),
        "data": data,
        "train": cfg.to_dict(),
    }
    if isinstance(data_config, DataConfig) and Path(data_config.path).exists():
        out["dataset"] = dataset_meta(data_config)  # the runner's frame sizes and step period
    return out


@torch.no_grad()
def _validate(model: nn.Module, loader: DataLoader[Batch], device: torch.device, seed: int) -> float:
    was_training = model.training
    model.eval()
    total = torch.zeros(2, dtype=torch.float64, device=device)
    devices = [device.index or 0] if device.type == "cuda" else []
    with torch.random.fork_rng(devices=devices):  # validation never perturbs the training RNG stream
        torch.manual_seed(seed)
        for batch in loader:
            batch = _to_device(batch, device)
            loss = cast(TrainablePolicy, model).compute_loss(batch)
            n = len(batch["action"])
            total += torch.stack([loss.detach().double() * n, torch.tensor(float(n), device=device)])
    if dist.is_initialized():
        dist.all_reduce(total)
    model.train(was_training)
    return float(total[0] / total[1].clamp(min=1))


def train(
    policy: nn.Module,
    train_ds: Dataset[Batch],
    cfg: TrainConfig,
    *,
    val_ds: Dataset[Batch] | None = None,
    normalizer: StateDictLike | None = None,
    data_config: Any = None,
    policy_type: str | None = None,
    resume_from: str | Path | None = None,
    progress: bool = True,
) -> TrainResult:
    """Train `policy` (must have ``compute_loss(batch)``) and write checkpoints under ``cfg.out_dir``.

    `resume_from` is a checkpoint directory (or a run's out_dir: its latest checkpoint); model,
    EMA, optimiser, scheduler, normaliser, step and RNG states are restored from it.
    """
    info, device, created_group = _setup(cfg)
    try:
        return _train(
            policy, train_ds, cfg, info, device, val_ds, normalizer, data_config, policy_type, resume_from, progress
        )
    finally:
        if created_group and dist.is_initialized():
            dist.destroy_process_group()


def _train(
    policy: nn.Module,
    train_ds: Dataset[Batch],
    cfg: TrainConfig,
    info: DistInfo,
    device: torch.device,
    val_ds: Dataset[Batch] | None,
    normalizer: StateDictLike | None,
    data_config: Any,
    policy_type: str | None,
    resume_from: str | Path | None,
    progress: bool,
) -> TrainResult:
    seed_everything(cfg.seed + info.rank)
    out_dir = Path(cfg.out_dir)
    n_train = len(cast(Sequence[Any], train_ds))
    if n_train == 0:
        raise ValueError("the training dataset is empty")
    base_sampler: DistributedSampler[int] = DistributedSampler(
        train_ds, num_replicas=info.world_size, rank=info.rank, shuffle=True, seed=cfg.seed, drop_last=False
    )
    batches_per_epoch = math.ceil(len(base_sampler) / cfg.batch_size)
    total_steps = cfg.steps if cfg.steps is not None else cast(int, cfg.epochs) * batches_per_epoch

    policy.to(device)
    if cfg.fast:  # 4-d weights (the image encoder's) channels-last; checkpoints store plain tensors
        to_channels_last(policy)
    policy.train()
    loss_module: nn.Module = LossModule(policy, fast_autocast(cfg, device))
    if info.enabled:  # broadcasts rank 0's weights, so the EMA copy below starts from them on every rank
        loss_module = DistributedDataParallel(loss_module, device_ids=[device.index] if device.type == "cuda" else None)
    optimizer = make_optimizer(policy, cfg)
    scheduler = make_scheduler(optimizer, cfg.warmup_steps, total_steps)
    ema = EMAModel(policy, power=cfg.ema_power, max_value=cfg.ema_max_decay, foreach=cfg.fast) if cfg.ema else None
    config = run_config(policy, cfg, data_config, policy_type)

    step = 0
    if resume_from is not None:
        ckpt = resolve_checkpoint(resume_from)
        state = load_checkpoint(
            ckpt,
            model=policy,
            ema_model=ema.averaged_model if ema is not None else None,
            optimizer=optimizer,
            scheduler=scheduler,
            normalizer=normalizer,
            restore_rng=info.is_main,
        )
        # Steps, epochs and the samples already consumed follow from the global batch alone, so any
        # layout with the same global batch continues the run (ceil(ceil(n/W)/B) = ceil(n/(W*B))).
        if state.batch_size * state.world_size != cfg.batch_size * info.world_size:
            raise ValueError(
                f"cannot resume exactly: checkpoint used batch_size={state.batch_size} x world_size={state.world_size}"
                f" = {state.batch_size * state.world_size} samples per step, this run has batch_size={cfg.batch_size}"
                f" x world_size={info.world_size} = {cfg.batch_size * info.world_size}"
            )
        if cfg.fast:
            _state_like_params(optimizer)
        if not info.is_main:  # only rank 0's generator state is stored; others re-derive theirs
            seed_everything(cfg.seed + info.rank + state.step)
        step = state.step
        if ema is not None:
            ema.optimization_step = step

    val_loader: DataLoader[Batch] | None = None
    if val_ds is not None and len(cast(Sequence[Any], val_ds)) > 0:
        val_sampler = _ShardSampler(len(cast(Sequence[Any], val_ds)), info.rank, info.world_size)
        val_loader = DataLoader(val_ds, batch_size=cfg.batch_size, sampler=val_sampler, num_workers=cfg.num_workers)
    eval_model = ema.averaged_model if ema is not None else policy

    result = TrainResult(step=step, out_dir=out_dir, last_checkpoint=None)
    metrics_path = out_dir / "metrics.jsonl"
    if info.is_main:
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "config.json").write_text(json.dumps(config, indent=2, sort_keys=True) + "\n")

    def log(record: dict[str, Any]) -> None:
        if info.is_main:
            with metrics_path.open("a") as f:
                f.write(json.dumps(record) + "\n")

    def checkpoint(at: int, epoch: int) -> None:
        if info.is_main:
            result.last_checkpoint = save_checkpoint(
                checkpoint_dir_for(out_dir, at),
                model=policy,
                config=config,
                trainer_state=TrainerState(
                    step=at, epoch=epoch, seed=cfg.seed, world_size=info.world_size, batch_size=cfg.batch_size
                ),
                ema_model=ema.averaged_model if ema is not None else None,
                optimizer=optimizer,
                scheduler=scheduler,
                normalizer=normalizer,
            )

    bar = Progress(
        TextColumn("[bold]train"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        TextColumn("{task.fields[info]}"),
        disable=not (progress and info.is_main),
    )
    epoch, skip = divmod(step, batches_per_epoch)
    seeded_ds = _SampleSeeded(train_ds, cfg.seed)
    window_loss = torch.zeros((), dtype=torch.float64, device=device)
    window_n = 0
    t0 = time.perf_counter()
    samples_per_step = cfg.batch_size * info.world_size
    governor = apply_cpu_threads(cfg.cpu_threads, device.type)
    with bar:
        task = bar.add_task("train", total=total_steps, completed=step, info="")
        while step < total_steps:
            base_sampler.set_epoch(epoch)
            order = full_batches(list(base_sampler), cfg.batch_size) if cfg.fast else list(base_sampler)
            loader = DataLoader(
                seeded_ds,
                batch_size=cfg.batch_size,
                sampler=_SkipSampler(order, skip * cfg.batch_size, epoch),
                num_workers=cfg.num_workers,
                worker_init_fn=_seed_worker,
                generator=torch.Generator().manual_seed(cfg.seed + epoch),
                pin_memory=device.type == "cuda",
            )
            for batch in loader:
                loss = loss_module(_to_device(batch, device))
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()
                scheduler.step()
                if ema is not None:
                    ema.step(policy)
                if governor is not None:
                    governor.tick()
                step += 1
                window_loss += loss.detach().double()
                window_n += 1
                last_in_epoch = step % batches_per_epoch == 0
                ckpt_epoch = epoch + 1 if last_in_epoch else epoch
                if step % cfg.log_every == 0 or step == total_steps:
                    if dist.is_initialized():  # log the mean over all ranks, not rank 0's shard
                        dist.all_reduce(window_loss)
                        window_loss /= info.world_size
                    mean = float(window_loss) / window_n
                    rate = (step - result.step) * samples_per_step / max(time.perf_counter() - t0, 1e-9)
                    result.train_losses.append((step, mean))
                    log({"step": step, "loss": mean, "lr": scheduler.get_last_lr()[0], "samples_per_s": rate})
                    bar.update(task, info=f"loss {mean:.4f}  {rate:.1f} samples/s")
                    window_loss.zero_()
                    window_n = 0
                if val_loader is not None and (step % cfg.val_every == 0 or step == total_steps):
                    val = _validate(eval_model, val_loader, device, cfg.seed)
                    result.val_losses.append((step, val))
                    log({"step": step, "val_loss": val})
                if step % cfg.checkpoint_every == 0 or step == total_steps:
                    checkpoint(step, ckpt_epoch)
                bar.update(task, completed=step)
                if step >= total_steps:
                    break
            epoch += 1
            skip = 0
    result.step = step
    return result
