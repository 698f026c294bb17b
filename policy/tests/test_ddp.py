"""Training on two ranks (torchrun, gloo on CPU) against one process with the doubled batch.

One module fixture runs everything (about 20 s on two busy cores): a one-process run with batch 8, then
``torchrun --nproc_per_node 2`` with batch 4 per rank (support/ddp_run.py) doing a fresh run and a
resume of the one-process checkpoint, then one process resuming the two-rank checkpoint. The
buffer has 16 training windows, so an epoch is 2 steps of 8 samples; checkpoints at steps 3
(mid-epoch) and 6.

Tolerance: the two layouts add the same numbers in another order (the mean of two 4-sample means
through the gradient all-reduce against one 8-sample mean; batch-4 and batch-8 kernels), which
moves losses by ~1e-7 relative, checked at 1e-5. AdamW divides each gradient by its running RMS,
so a parameter whose true gradient is zero (the keypoint convolution's bias: a spatial softmax does
not see a constant shift) moves by normalised rounding noise, different in the two runs; weights
are therefore compared by norm, relative to how far training moved them: measured 3e-4, checked at
1e-2 (three steps fewer is 0.2).
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import pytest
import torch
from fixtures import make_replay_buffer
from safetensors.torch import load_file
from support.ddp_run import (
    CHECKPOINT_EVERY,
    EPISODE_LENGTHS,
    FRAME_SIZE,
    SEED,
    STEPS,
    Job,
    ProbedPolicy,
    Record,
    load_record,
    policy_config,
    run_job,
)

from tilde_policy.checkpoint import checkpoint_dir_for, load_checkpoint
from tilde_policy.train import TrainResult
from tilde_policy.train_jobs import resume_batch_size, resume_training

BATCH = 4  # per rank; the one-process runs take 2 * BATCH
N_TRAIN = 16  # training windows: EPISODE_LENGTHS[0] - 3 + EPISODE_LENGTHS[1] - 3
STEPS_PER_EPOCH = N_TRAIN // (2 * BATCH)
REL_WEIGHTS = 1e-2
REL_LOSS = 1e-5
WORKER = Path(__file__).parent / "support" / "ddp_run.py"
REPO = Path(__file__).resolve().parents[2]


@dataclass
class Runs:
    root: Path
    one: Record  # one process, batch 8, steps 1..6
    two: tuple[Record, Record]  # two ranks, batch 4, steps 1..6
    two_resumed: tuple[Record, Record]  # two ranks resuming `one` at step 3
    one_resumed: TrainResult  # one process resuming `two` at step 3 (tilde-policy train --resume's job)

    def out(self, name: str) -> Path:
        return self.root / name


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def torchrun(jobs: list[Job], jobs_file: Path, timeout: float = 240) -> None:
    jobs_file.write_text(json.dumps([asdict(j) for j in jobs]))
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO / "sdk"), str(REPO / "policy"), env.get("PYTHONPATH", "")])
    env["OMP_NUM_THREADS"] = "1"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2",
           "--master_addr", "127.0.0.1", "--master_port", str(_free_port()), str(WORKER), str(jobs_file)]  # fmt: skip
    proc = subprocess.Popen(
        cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)  # torchrun and the two ranks it started
        out, err = proc.communicate()
        pytest.fail(f"torchrun ran past {timeout} s:\n{out[-3000:]}\n{err[-6000:]}")
    assert proc.returncode == 0, f"torchrun failed ({proc.returncode}):\n{out[-3000:]}\n{err[-6000:]}"


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> Runs:
    root = tmp_path_factory.mktemp("ddp")
    buffer = str(make_replay_buffer(root / "rb.zarr", len(EPISODE_LENGTHS), EPISODE_LENGTHS, FRAME_SIZE, 0))
    one = run_job(Job(buffer, str(root / "one"), 2 * BATCH, str(root / "one")))
    mid_one = checkpoint_dir_for(root / "one", CHECKPOINT_EVERY)
    torchrun(
        [
            Job(buffer, str(root / "two"), BATCH, str(root / "two")),
            Job(buffer, str(root / "two_resumed"), BATCH, str(root / "two_resumed"), resume=str(mid_one)),
        ],
        root / "jobs.json",
    )
    mid_two = checkpoint_dir_for(root / "two", CHECKPOINT_EVERY)
    one_resumed = resume_training(mid_two, buffer, root / "one_resumed", {}, progress=False)
    return Runs(
        root=root,
        one=one,
        two=(load_record(root / "two", 0), load_record(root / "two", 1)),
        two_resumed=(load_record(root / "two_resumed", 0), load_record(root / "two_resumed", 1)),
        one_resumed=one_resumed,
    )


def _weights(run_dir: Path, file: str, step: int = STEPS) -> dict[str, torch.Tensor]:
    return dict(load_file(str(checkpoint_dir_for(run_dir, step) / file)))


def _rel_distance(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor], start: dict[str, torch.Tensor]) -> float:
    """|a - b| / |a - start| over all tensors together."""
    diff = torch.cat([(a[k] - b[k]).flatten() for k in a])
    moved = torch.cat([(a[k] - start[k]).flatten() for k in a])
    return float(diff.norm() / moved.norm())


def _initial_weights() -> dict[str, torch.Tensor]:
    torch.manual_seed(SEED)
    return ProbedPolicy(policy_config()).state_dict()


def _assert_losses_close(got: list[tuple[int, float]], want: list[tuple[int, float]]) -> None:
    assert [s for s, _ in got] == [s for s, _ in want]
    for (step, a), (_, b) in zip(got, want, strict=True):
        assert math.isfinite(a) and a == pytest.approx(b, rel=REL_LOSS), step


# --------------------------------------------------------------------------------------------- data


def test_each_rank_reads_its_own_shard_of_the_one_process_batch(runs: Runs) -> None:
    r0, r1 = runs.two
    assert len(r0.steps) == len(r1.steps) == len(runs.one.steps) == STEPS
    for epoch in range(STEPS // STEPS_PER_EPOCH):
        at = slice(epoch * STEPS_PER_EPOCH, (epoch + 1) * STEPS_PER_EPOCH)
        seen0 = [i for s in r0.steps[at] for i in s["indices"]]
        seen1 = [i for s in r1.steps[at] for i in s["indices"]]
        assert len(seen0) == len(set(seen0)) == len(seen1) == len(set(seen1)) == N_TRAIN // 2
        assert not set(seen0) & set(seen1), epoch  # disjoint
        assert set(seen0) | set(seen1) == set(range(N_TRAIN)), epoch  # covering the epoch
    # and at every step the two shards are exactly the one-process batch of that step
    for k, (a, b, ref) in enumerate(zip(r0.steps, r1.steps, runs.one.steps, strict=True)):
        assert len(a["indices"]) == len(b["indices"]) == BATCH
        assert sorted(a["indices"] + b["indices"]) == sorted(ref["indices"]), k + 1
    # a resume under the other layout, mid-epoch, goes on with the samples the straight run had
    for k, (a, b) in enumerate(zip(runs.two_resumed[0].steps, runs.two_resumed[1].steps, strict=True)):
        assert sorted(a["indices"] + b["indices"]) == sorted(runs.one.steps[CHECKPOINT_EVERY + k]["indices"])


# ------------------------------------------------------------------------------------------ weights


def test_ranks_hold_identical_weights_after_every_step(runs: Runs) -> None:
    for r0, r1 in (runs.two, runs.two_resumed):
        assert [s["hash_before"] for s in r0.steps] == [s["hash_before"] for s in r1.steps]
        assert r0.final_hash == r1.final_hash and r0.final_step == r1.final_step == STEPS
    hashes = [s["hash_before"] for s in runs.two[0].steps] + [runs.two[0].final_hash]
    assert len(set(hashes)) == STEPS + 1  # every step changed the weights, so equal hashes mean something


def test_two_ranks_match_one_process_with_the_doubled_batch(runs: Runs) -> None:
    r0, _ = runs.two
    assert runs.two[0].steps[0]["hash_before"] == runs.one.steps[0]["hash_before"]  # the same start
    _assert_losses_close(r0.train_losses, runs.one.train_losses)  # logged: the mean over both ranks
    _assert_losses_close(r0.val_losses, runs.one.val_losses)  # 5 val windows: no sample counted twice
    start = _initial_weights()
    for file in ("model.safetensors", "ema_model.safetensors"):
        want = _weights(runs.out("one"), file)
        assert _rel_distance(want, _weights(runs.out("two"), file), start) < REL_WEIGHTS, file
    # the tolerance separates runs: three steps fewer is 0.2, far outside it
    mid = _weights(runs.out("one"), "model.safetensors", CHECKPOINT_EVERY)
    assert _rel_distance(_weights(runs.out("one"), "model.safetensors"), mid, start) > 10 * REL_WEIGHTS


# ------------------------------------------------------------------------------------- checkpoints


def test_checkpoints_and_logs_are_written_once_by_rank_0(runs: Runs) -> None:
    r0, r1 = runs.two
    assert r0.saved_at == [CHECKPOINT_EVERY, STEPS] and r1.saved_at == []
    assert runs.two_resumed[0].saved_at == [STEPS] and runs.two_resumed[1].saved_at == []
    ckpts = runs.out("two") / "checkpoints"
    assert sorted(p.name for p in ckpts.iterdir()) == [f"{CHECKPOINT_EVERY:08d}", f"{STEPS:08d}"]  # no .tmp left
    state = load_checkpoint(ckpts / f"{STEPS:08d}")
    assert (state.step, state.world_size, state.batch_size) == (STEPS, 2, BATCH)
    lines = [json.loads(line) for line in (runs.out("two") / "metrics.jsonl").read_text().splitlines()]
    assert [rec["step"] for rec in lines if "loss" in rec] == list(range(1, STEPS + 1))
    assert [rec["step"] for rec in lines if "val_loss" in rec] == [CHECKPOINT_EVERY, STEPS]


# ------------------------------------------------------------------------------------------ resume


def test_a_two_rank_run_resumes_in_one_process(runs: Runs) -> None:
    res = runs.one_resumed
    assert res.step == STEPS and res.last_checkpoint == checkpoint_dir_for(runs.out("one_resumed"), STEPS)
    state = load_checkpoint(res.last_checkpoint)
    assert (state.world_size, state.batch_size) == (1, 2 * BATCH)  # batch 4 x 2 ranks became 8 x 1
    _assert_losses_close(res.train_losses, runs.one.train_losses[CHECKPOINT_EVERY:])
    start = _initial_weights()
    want = _weights(runs.out("one"), "model.safetensors")
    assert _rel_distance(want, _weights(runs.out("one_resumed"), "model.safetensors"), start) < REL_WEIGHTS


def test_a_one_process_run_resumes_on_two_ranks(runs: Runs) -> None:
    r0, _ = runs.two_resumed
    assert r0.final_step == STEPS and len(r0.steps) == STEPS - CHECKPOINT_EVERY
    _assert_losses_close(r0.train_losses, runs.one.train_losses[CHECKPOINT_EVERY:])
    state = load_checkpoint(checkpoint_dir_for(runs.out("two_resumed"), STEPS))
    assert (state.step, state.world_size, state.batch_size) == (STEPS, 2, BATCH)
    start = _initial_weights()
    want = _weights(runs.out("one"), "model.safetensors")
    assert _rel_distance(want, _weights(runs.out("two_resumed"), "model.safetensors"), start) < REL_WEIGHTS


def test_resume_needs_a_layout_with_the_same_global_batch(runs: Runs) -> None:
    mid = checkpoint_dir_for(runs.out("two"), CHECKPOINT_EVERY)
    assert [resume_batch_size(mid, w) for w in (1, 2, 4, 8)] == [8, 4, 2, 1]
    with pytest.raises(ValueError, match="does not split over 3 processes"):
        resume_batch_size(mid, 3)
    with pytest.raises(ValueError, match="cannot resume exactly"):
        resume_training(mid, runs.root / "rb.zarr", runs.root / "refused", {"batch_size": BATCH}, progress=False)
