"""Tiny training runs for policy/tests/test_ddp.py, in one process or under torchrun.

    python -m torch.distributed.run --nproc_per_node 2 ... policy/tests/support/ddp_run.py JOBS.json

runs the jobs of JOBS.json (a list of `Job` dicts) one after the other on every rank, in one gloo
process group, and writes
``<job.record>.rank<r>.json`` per rank (`Record`): the sample indices of each step, a sha256 of the
parameters before each step and after the last, the logged losses and the steps at which this
rank wrote a checkpoint. Imported, `run_job` does the same in the calling process (rank 0 of 1).

The policy is a BC MLP on an 8-channel ResNet encoder: its loss draws no random numbers, so every
random draw of a step is the data augmentation (rotation, crop, joint noise), which the loop seeds
per sample; a 2-rank run and a one-process run with the doubled batch then see the same numbers.
"""

from __future__ import annotations

import hashlib
import json
import sys
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch
import torch.distributed as dist
from torch import nn
from torch.utils.data import Dataset

import tilde_policy.train as train_module
from tilde_policy.config.configuration_data import DataConfig
from tilde_policy.config.configuration_models import BCConfig
from tilde_policy.config.configuration_train import TrainConfig
from tilde_policy.data import make_datasets
from tilde_policy.models import BCPolicy

SEED = 7
STEPS = 6
CHECKPOINT_EVERY = 3  # mid-epoch: 16 training windows / global batch 8 = 2 steps per epoch
EPISODE_LENGTHS = (11, 11, 8)  # windows: 8 + 8 for training (episodes 0, 1), 5 for validation (episode 2)
FRAME_SIZE = (20, 28)
IMAGE_SIZE = (16, 24)


def data_config(buffer: str | Path) -> DataConfig:
    return DataConfig(
        path=str(buffer),
        cameras=("wrist",),
        n_obs_steps=2,
        horizon=8,
        n_action_steps=4,
        downsample=1,
        val_episodes=(2,),
        image_size=IMAGE_SIZE,
        rotation_deg=10.0,
        joint_noise_mm=1.0,
    )


def policy_config() -> BCConfig:
    return BCConfig(
        cameras=("wrist",),
        image_size=IMAGE_SIZE,
        horizon=8,
        n_action_steps=4,
        encoder_width=8,
        encoder_stem="small",
        num_keypoints=8,
        hidden_dims=(32,),
    )


def train_config(out: str | Path, batch_size: int) -> TrainConfig:
    return TrainConfig(
        out_dir=str(out),
        steps=STEPS,
        batch_size=batch_size,
        lr=1e-3,
        warmup_steps=0,
        seed=SEED,
        val_every=CHECKPOINT_EVERY,
        checkpoint_every=CHECKPOINT_EVERY,
        log_every=1,
        cpu_threads=1,
    )


def param_hash(module: nn.Module) -> str:
    h = hashlib.sha256()
    for name, p in sorted(module.named_parameters()):
        h.update(name.encode())
        h.update(p.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


class ProbedDataset(Dataset[dict[str, Any]]):
    """The dataset with each item's index added as ``item["index"]`` (the policy ignores it)."""

    def __init__(self, dataset: Dataset[dict[str, Any]]) -> None:
        self.dataset = dataset

    def __len__(self) -> int:
        return len(self.dataset)  # type: ignore[arg-type]

    def __getitem__(self, i: int) -> dict[str, Any]:
        return {**self.dataset[i], "index": i}


class ProbedPolicy(BCPolicy):
    """BCPolicy (same state_dict and config) noting, at each training loss, the batch's sample indices
    and a hash of the weights the step starts from (validation calls, without "index", are skipped)."""

    def __init__(self, config: BCConfig) -> None:
        super().__init__(config)
        self.steps: list[dict[str, Any]] = []

    def compute_loss(self, batch: dict[str, Any]) -> torch.Tensor:
        if "index" in batch:
            self.steps.append({"indices": [int(i) for i in batch["index"]], "hash_before": param_hash(self)})
        return super().compute_loss(batch)


@dataclass
class Job:
    buffer: str
    out: str
    batch_size: int
    record: str
    resume: str | None = None


@dataclass
class Record:
    rank: int
    world_size: int
    steps: list[dict[str, Any]] = field(default_factory=list)
    final_hash: str = ""
    final_step: int = 0
    train_losses: list[tuple[int, float]] = field(default_factory=list)
    val_losses: list[tuple[int, float]] = field(default_factory=list)
    saved_at: list[int] = field(default_factory=list)


def run_job(job: Job) -> Record:
    """One training run (fresh, or resumed from `job.resume`), noted in a `Record` and written to
    ``<job.record>.rank<r>.json``."""
    info = train_module.dist_info_from_env()
    torch.manual_seed(SEED)  # the same initial weights in every process (DDP broadcasts rank 0's anyway)
    policy = ProbedPolicy(policy_config())
    dcfg = data_config(job.buffer)
    train_ds, val_ds, normalizer = make_datasets(dcfg)
    record = Record(rank=info.rank, world_size=info.world_size)
    names = vars(train_module)  # the loop calls save_checkpoint through its module globals
    save: Callable[..., Path] = names["save_checkpoint"]

    def spy(ckpt_dir: str | Path, **kw: Any) -> Path:
        record.saved_at.append(int(Path(ckpt_dir).name))
        return save(ckpt_dir, **kw)

    names["save_checkpoint"] = spy  # notes which rank writes checkpoints
    try:
        result = train_module.train(
            policy,
            ProbedDataset(train_ds),
            train_config(job.out, job.batch_size),
            val_ds=val_ds,
            normalizer=normalizer,
            data_config=dcfg,
            resume_from=job.resume,
            progress=False,
        )
    finally:
        names["save_checkpoint"] = save
    record.steps = policy.steps
    record.final_hash = param_hash(policy)
    record.final_step = result.step
    record.train_losses = result.train_losses
    record.val_losses = result.val_losses
    Path(f"{job.record}.rank{info.rank}.json").write_text(json.dumps(asdict(record)))
    return record


def load_record(record: str | Path, rank: int) -> Record:
    return Record(**json.loads(Path(f"{record}.rank{rank}.json").read_text()))


def main(argv: list[str]) -> int:
    # One process group for all jobs: train() uses a group it finds and leaves it up. (Each train()
    # making and destroying its own, twice in one torchrun process, can hang the second rendezvous on
    # the first one's keys in torchrun's store.)
    dist.init_process_group(backend="gloo")
    try:
        for job in json.loads(Path(argv[0]).read_text()):
            run_job(Job(**job))
    finally:
        dist.destroy_process_group()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
