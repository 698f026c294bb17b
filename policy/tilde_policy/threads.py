"""Torch's CPU threads from the cores actually free, not from nproc.

On a shared machine a thread per core makes every OpenMP barrier wait for the thread that shares
its core with other work: a fresh clone's `make demo` trained 6x slower with one of two cores
taken (issue 24). So the thread count follows the cores the others leave free, re-checked as the
load changes. OpenMP's wait policy is left as it is: OMP_WAIT_POLICY=PASSIVE made two threads on a
quiet machine 2x slower to train and 4x slower to infer (futex sleeps at every barrier), where one
thread on the free core already holds the slowdown under 2x (bench/policy_busy.py).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

PROC_STAT = "/proc/stat"


def allowed_cpus() -> list[int]:
    """The CPUs this process may run on (its affinity), not the machine's count."""
    try:
        return sorted(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return list(range(os.cpu_count() or 1))


def _cpu_times(cpus: list[int]) -> tuple[float, float] | None:
    """(busy, total) jiffies summed over `cpus`, from /proc/stat; None where it cannot be read. Niced
    work counts as busy only to a process that is niced itself (to any other it yields)."""
    try:
        with open(PROC_STAT, encoding="ascii") as f:
            lines = f.read().splitlines()
    except OSError:
        return None
    want = {f"cpu{c}" for c in cpus}
    niced = os.nice(0) > 0
    busy = total = 0.0
    for line in lines:
        parts = line.split()
        if not parts or parts[0] not in want:
            continue
        v = [float(x) for x in parts[1:]]
        idle = v[3] + (v[4] if len(v) > 4 else 0.0)  # idle + iowait
        if not niced:
            idle += v[1]  # niced work yields to ours: free to a process that is not niced
        t = sum(v[:8])  # guest time is already in user
        busy += t - idle
        total += t
    return (busy, total) if total > 0 else None


@dataclass(frozen=True)
class _Snapshot:
    times: tuple[float, float] | None  # (busy, total) jiffies of the allowed CPUs
    own_s: float  # this process's CPU time
    at: float  # monotonic


def _snapshot(cpus: list[int]) -> _Snapshot:
    return _Snapshot(_cpu_times(cpus), time.process_time(), time.monotonic())


def _others_busy(a: _Snapshot, b: _Snapshot, n_cpus: int) -> float | None:
    """Cores other processes kept busy between two snapshots (this process's own CPU time taken out)."""
    if a.times is None or b.times is None or b.times[1] <= a.times[1] or b.at <= a.at:
        return None
    share = (b.times[0] - a.times[0]) / (b.times[1] - a.times[1])  # busy fraction of the allowed cores
    own = (b.own_s - a.own_s) / (b.at - a.at)  # cores this process used (in busy: see _cpu_times)
    return max(0.0, share * n_cpus - own)


def others_busy_cores(sample_s: float = 0.2) -> float | None:
    """How many of the allowed cores other processes keep busy, sampled over `sample_s`; None where
    /proc/stat is not there."""
    cpus = allowed_cpus()
    a = _snapshot(cpus)
    time.sleep(sample_s)
    return _others_busy(a, _snapshot(cpus), len(cpus))


def choose_threads(free_cores: float, allowed: int, most: int | None = None) -> int:
    """A thread per core the others leave free (a core counts once 70 % of it is free), at least
    one, at most `allowed` (and `most`)."""
    n = int(free_cores + 0.3)
    top = allowed if most is None else min(allowed, most)
    return max(1, min(top, n))


@dataclass
class ThreadGovernor:
    """Sets torch's thread count from the free cores (`apply`: sampled for `sample_s`), then again
    every `every_s` from the load seen since (`tick`: call it often, e.g. each training step; it never
    waits). `most`: an upper bound (None: the allowed CPUs)."""

    every_s: float = 10.0
    most: int | None = None
    sample_s: float = 0.2
    threads: int = 0
    _last: _Snapshot | None = None

    def apply(self) -> int:
        busy = others_busy_cores(self.sample_s)
        self._last = _snapshot(allowed_cpus())
        return self._set(busy)

    def tick(self) -> int:
        if self._last is None:
            return self.apply()
        if time.monotonic() - self._last.at < self.every_s:
            return self.threads
        cpus = allowed_cpus()
        now = _snapshot(cpus)
        busy = _others_busy(self._last, now, len(cpus))
        self._last = now
        return self._set(busy)

    def _set(self, busy: float | None) -> int:
        import torch

        cpus = len(allowed_cpus())
        n = choose_threads(cpus - busy if busy is not None else float(cpus), cpus, self.most)
        if n != torch.get_num_threads():
            torch.set_num_threads(n)
        self.threads = n
        return n


def check_cpu_threads(value: object) -> None:
    """A cpu_threads setting: None (keep torch's), "auto" (ThreadGovernor) or a positive count."""
    fixed = isinstance(value, int) and not isinstance(value, bool) and value > 0
    if not (value is None or value == "auto" or fixed):
        raise ValueError(f"cpu_threads must be None, 'auto' or a positive integer, got {value!r}")


def apply_cpu_threads(value: int | str | None, device: str) -> ThreadGovernor | None:
    """Puts a cpu_threads setting in force: a count fixes torch's threads now; "auto" on the CPU
    returns the governor, applied once (tick() it as the work goes on); else None."""
    if value == "auto" and device == "cpu":
        governor = ThreadGovernor()
        governor.apply()
        return governor
    if isinstance(value, int):
        import torch

        torch.set_num_threads(value)
    return None
