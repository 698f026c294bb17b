"""Policy speed on a shared machine: the same training and the same inference quiet and with one core
kept busy by another process (a Python spin loop), in one run. Run with `make bench B=policy`.

- policy.train_slowdown_busy_core: compact DP training steps (batch 64, 96x128, tilde_policy.threads'
  ThreadGovernor choosing the threads from the free cores), time per step busy over quiet. Target <= 2.0.
- policy.infer_slowdown_busy_core: one compact DDIM-10 chunk (batch 1), the same way. Target <= 2.0.
- ..._fixed: the same with a thread per allowed CPU (what ran before).

Each figure is measured in a fresh process; the busy
process starts before and stops after it. What it does not show: a machine with more cores, or a
load that changes while the run is short.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

SPIN = "while True: pass"


def _bench_policy() -> Any:
    """bench/policy.py, beside this file (its COMPACT configuration and random observations)."""
    spec = importlib.util.spec_from_file_location("bench_policy", Path(__file__).with_name("policy.py"))
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def worker(kind: str, mode: str, reps: int) -> dict[str, float]:
    """In a fresh process: the median seconds per training step or per chunk."""
    import torch

    from tilde_policy.models import DiffusionPolicy, make_policy
    from tilde_policy.threads import ThreadGovernor, allowed_cpus

    bp = _bench_policy()
    compact, obs_of = bp.COMPACT, bp._obs  # bench/policy.py's definitions

    threads = ThreadGovernor().apply() if mode == "auto" else len(allowed_cpus())
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    times: list[float] = []
    if kind == "train":
        policy = make_policy(compact).train()
        opt = torch.optim.AdamW(policy.parameters(), lr=1e-4)
        action = torch.rand(64, compact.horizon, compact.action_dim) * 2 - 1
        data = {"obs": obs_of(compact, 64, "cpu"), "action": action}

        def one() -> None:
            opt.zero_grad(set_to_none=True)
            policy.compute_loss(data).backward()  # type: ignore[no-untyped-call]
            opt.step()
    else:
        dp = DiffusionPolicy(compact).eval()
        obs = obs_of(compact, 1, "cpu")

        def one() -> None:
            with torch.inference_mode():
                dp.predict_action(obs)

    one()  # warm-up
    for _ in range(reps):
        t0 = time.perf_counter()
        one()
        times.append(time.perf_counter() - t0)
    return {"s": statistics.median(times), "threads": float(threads)}


def measure(kind: str, mode: str, busy: bool, reps: int) -> dict[str, float]:
    spin = subprocess.Popen([sys.executable, "-c", SPIN]) if busy else None
    try:
        if spin is not None:
            time.sleep(0.5)  # the spinner running, so the governor sees it
        out = subprocess.run(
            [sys.executable, __file__, "--worker", kind, mode, str(reps)],
            capture_output=True,
            text=True,
            check=True,
            env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)},
        )
    finally:
        if spin is not None:
            spin.kill()
            spin.wait()
    result: dict[str, float] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worker", nargs=3, metavar=("KIND", "MODE", "REPS"), help=argparse.SUPPRESS)
    ap.add_argument("--train-reps", type=int, default=15)
    ap.add_argument("--infer-reps", type=int, default=30)
    a = ap.parse_args()
    if a.worker:
        kind, mode, reps = a.worker
        print(json.dumps(worker(kind, mode, int(reps))))
        return 0
    for kind, reps in (("train", a.train_reps), ("infer", a.infer_reps)):
        for mode in ("auto", "fixed"):
            quiet = measure(kind, mode, False, reps)
            busy = measure(kind, mode, True, reps)
            suffix = "" if mode == "auto" else "_fixed"
            print(
                f"BENCH policy.{kind}_slowdown_busy_core{suffix} {busy['s'] / quiet['s']:.2f} x "
                f"(quiet {quiet['s'] * 1e3:.0f} ms with {quiet['threads']:.0f} threads, busy "
                f"{busy['s'] * 1e3:.0f} ms with {busy['threads']:.0f}; compact, "
                f"{'batch 64 step' if kind == 'train' else 'DDIM-10 chunk'})",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
