"""Replay: an episode recorded on one virtual DeltaHand is played on another, after a
bounded ramp from wherever that hand starts; the targets it receives are the episode's."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from tilde_sdk.clients.deltahand import DeltaHand
from tilde_sdk.protocol import messages as m
from tilde_sdk.recorder import EpisodeRecorder, EpisodeSettings, EpisodeSources, load_episode
from tilde_sdk.recorder.desired import desired_targets
from tilde_sdk.sim import VirtualDeltaHand
from tilde_sdk.tools.replay import ReplayProgress, replay


def _record(folder: Path, seconds: float) -> Path:
    with VirtualDeltaHand(mode="realtime", storage=folder.parent / "a.flash") as sim, DeltaHand(sim.host) as hand:
        rec = EpisodeRecorder(folder, 0, EpisodeSources(deltahand=hand), EpisodeSettings(task="replay-test"))
        hand.position_mode()
        rec.start()
        t0 = time.monotonic()
        while (t := time.monotonic() - t0) < seconds:
            targets = [10.0 + 3.0 * math.sin(2 * math.pi * 0.5 * t + j) for j in range(12)]
            rec.log_action(hand.set_targets(targets))
            time.sleep(0.01)
        rec.stop(complete=True, end_reason="done")
    return folder


def test_replay_ramps_then_plays_the_recorded_targets(tmp_path: Path) -> None:
    ep_path = _record(tmp_path / "episode_000000", 1.5)
    with load_episode(ep_path) as ep:
        des = desired_targets(ep)
    assert des.source == "actions" and len(des.host_time) > 100

    phases: list[ReplayProgress] = []
    with VirtualDeltaHand(mode="realtime", start_um=3000) as sim, DeltaHand(sim.host) as hand:
        seen: list[m.JointState] = []
        hand.subscribe(m.JointState, lambda r: seen.append(r.message) if isinstance(r.message, m.JointState) else None)
        start_pos = hand.positions_mm()
        rep = replay(hand, ep_path, on_progress=phases.append)
        time.sleep(0.1)  # the board's slew limit finishes the last step
        end = hand.wait_for(m.JointState)

    assert np.allclose(start_pos, 3.0, atol=0.1)  # far from the episode's first pose
    assert rep.source == "actions" and rep.targets_sent == len(des.host_time)
    # At most 0.25 mm per 10 ms tick: the ramp cannot be faster than the largest distance allows.
    ticks = math.ceil(float(np.max(np.abs(des.target_mm[0] - start_pos))) / 0.25)
    assert rep.ramp_s >= 0.9 * (ticks - 1) * 0.01
    ramp = [p for p in phases if p.phase == "ramp"]
    assert ramp and phases[-1].phase == "play" and phases[-1].fraction == 1.0
    # Bounded steps: no target ever jumped by more than a tick's step (0.25 mm) plus slew rounding.
    # (In IDLE the reported target is meaningless; POSITION starts from the measured pose.)
    tgt = np.array([s.target_um for s in seen if s.mode == m.Mode.POSITION], dtype=float) / 1000.0
    assert np.allclose(tgt[0], start_pos, atol=0.3)  # at most one ramp step in
    assert float(np.max(np.abs(np.diff(tgt, axis=0)))) < 0.3
    # The last target the hand holds is the episode's last one, and the hand tracks it.
    assert np.allclose(np.asarray(end.target_um) / 1000.0, des.target_mm[-1], atol=0.002)
    assert rep.tracking_mae_mm < 0.3
    assert abs(rep.play_s - rep.episode_s) < 0.3
