"""Thread counts from the free cores (tilde_policy.threads), on a stand-in /proc/stat."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from tilde_policy import threads as th


def _stat(path: Path, per_cpu: list[tuple[int, int, int, int]]) -> None:
    """cpuN user nice system idle (iowait etc. 0), jiffies."""
    lines = ["cpu 0 0 0 0 0 0 0 0 0 0"]
    lines += [f"cpu{i} {u} {n} {s} {idle} 0 0 0 0 0 0" for i, (u, n, s, idle) in enumerate(per_cpu)]
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize(
    ("free", "allowed", "most", "want"),
    [(2.0, 2, None, 2), (1.0, 2, None, 1), (1.6, 2, None, 1), (1.75, 2, None, 2), (0.1, 2, None, 1), (8.0, 4, 3, 3)],
)
def test_a_thread_per_free_core(free: float, allowed: int, most: int | None, want: int) -> None:
    assert th.choose_threads(free, allowed, most) == want


def test_other_work_is_measured_without_our_own(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Two CPUs over 1 s (100 jiffies each): 150 busy jiffies of which this process used 0.5 s: the
    others kept one core busy. Niced work is free to a process that is not niced."""
    stat = tmp_path / "stat"
    monkeypatch.setattr(th, "PROC_STAT", str(stat))
    monkeypatch.setattr(th, "allowed_cpus", lambda: [0, 1])
    monkeypatch.setattr("os.nice", lambda inc: 0)
    _stat(stat, [(0, 0, 0, 100), (0, 0, 0, 100)])
    a = th._snapshot([0, 1])
    _stat(stat, [(100, 0, 0, 100), (30, 20, 0, 150)])  # since: cpu0 all user; cpu1 30 user, 20 niced, 50 idle
    b = th._Snapshot(th._cpu_times([0, 1]), a.own_s + 0.5, a.at + 1.0)
    assert th._others_busy(a, b, 2) == pytest.approx(0.8)  # 130 of 200 busy = 1.3 cores, less our 0.5
    monkeypatch.setattr("os.nice", lambda inc: 19)
    b = th._Snapshot(th._cpu_times([0, 1]), a.own_s + 0.5, a.at + 1.0)
    assert th._others_busy(a, b, 2) == pytest.approx(1.0)  # niced ourselves: the niced 20 count


def test_the_governor_follows_the_load(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    stat = tmp_path / "stat"
    monkeypatch.setattr(th, "PROC_STAT", str(stat))
    monkeypatch.setattr(th, "allowed_cpus", lambda: [0, 1])
    monkeypatch.setattr("os.nice", lambda inc: 0)
    before = torch.get_num_threads()
    busy = {"others": 1.0}
    monkeypatch.setattr(th, "others_busy_cores", lambda sample_s=0.2: busy["others"])
    try:
        g = th.ThreadGovernor(every_s=0.0)
        assert g.apply() == 1 and torch.get_num_threads() == 1
        _stat(stat, [(0, 0, 0, 100), (0, 0, 0, 100)])
        g._last = th._Snapshot(th._cpu_times([0, 1]), 0.0, 0.0)
        _stat(stat, [(10, 0, 0, 190), (0, 0, 0, 200)])  # quiet since: only 0.1 core busy
        monkeypatch.setattr("time.process_time", lambda: 0.0)
        assert g.tick() == 2 and torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)


def test_cpu_threads_is_checked() -> None:
    from tilde_policy.config.configuration_train import TrainConfig

    assert TrainConfig(steps=1, cpu_threads="auto").cpu_threads == "auto"
    with pytest.raises(ValueError, match="cpu_threads"):
        TrainConfig(steps=1, cpu_threads=0)
    with pytest.raises(ValueError, match="cpu_threads"):
        TrainConfig(steps=1, cpu_threads="all")
