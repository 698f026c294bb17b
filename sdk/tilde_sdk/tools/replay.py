"""Replay a recorded episode's desired targets on the DeltaHand, on their own timestamps.

Safe start: the hand goes to POSITION mode holding where it is, then ramps in bounded
steps to the episode's first pose, and only then plays the episode. Targets are clipped
to the board's limits. While it plays, the episode's targets are logged as host actions
through `log_action` (a recorder's, so a replay can itself be recorded).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from ..clients.deltahand import DeltaHand
from ..desired_source import DesiredSource
from ..protocol import messages as m
from ..recorder.desired import desired_targets
from ..recorder.reader import Episode, load_episode


@dataclass(frozen=True)
class ReplayProgress:
    phase: str  # "ramp" or "play"
    elapsed_s: float
    fraction: float  # of the phase


@dataclass(frozen=True)
class ReplayReport:
    source: str
    targets_sent: int
    ramp_s: float
    play_s: float
    episode_s: float
    tracking_mae_mm: float  # mean |measured - target| over the play, all joints


def ramp_to(
    hand: DeltaHand,
    goal_mm: npt.NDArray[np.float64],
    *,
    max_step_mm: float = 0.25,
    tick_hz: float = 100.0,
    tol_mm: float = 0.5,
    timeout_s: float = 10.0,
    on_progress: Callable[[ReplayProgress], None] | None = None,
) -> float:
    """From the measured pose to `goal_mm` in steps of at most `max_step_mm` per tick, then
    until every joint is within `tol_mm`. Returns the seconds it took."""
    lim = hand.limits()
    goal = np.clip(goal_mm, lim.min_mm, lim.max_mm)
    cur = np.clip(hand.positions_mm(), lim.min_mm, lim.max_mm)
    hand.set_targets(cur, clip=True)
    hand.enter_mode(m.Mode.POSITION)
    start = cur.copy()
    total = max(float(np.max(np.abs(goal - start))), 1e-9)
    t0 = time.monotonic()
    period = 1.0 / tick_hz
    next_t = t0
    while True:
        cur = cur + np.clip(goal - cur, -max_step_mm, max_step_mm)
        hand.set_targets(cur, clip=True)
        if on_progress is not None:
            on_progress(ReplayProgress("ramp", time.monotonic() - t0, 1.0 - float(np.max(np.abs(goal - cur))) / total))
        if np.allclose(cur, goal) and float(np.max(np.abs(hand.positions_mm() - goal))) <= tol_mm:
            return time.monotonic() - t0
        if time.monotonic() - t0 > timeout_s:
            raise TimeoutError(f"the hand did not reach the episode's first pose within {timeout_s:g} s")
        next_t += period
        time.sleep(max(0.0, next_t - time.monotonic()))


def replay(
    hand: DeltaHand,
    episode: Episode | str | Path,
    *,
    source: DesiredSource = "auto",
    speed: float = 1.0,
    max_step_mm: float = 0.25,
    on_progress: Callable[[ReplayProgress], None] | None = None,
    log_action: Callable[[tuple[int, ...], float], object] | None = None,
) -> ReplayReport:
    """Plays `episode`'s desired targets on `hand` at `speed` times their recorded pace."""
    if speed <= 0:
        raise ValueError(f"speed must be > 0, got {speed}")
    ep = load_episode(Path(episode)) if not isinstance(episode, Episode) else episode
    des = desired_targets(ep, source)
    times = (des.host_time - des.host_time[0]) / speed
    ramp_s = ramp_to(hand, des.target_mm[0], max_step_mm=max_step_mm, on_progress=on_progress)
    t0 = time.monotonic()
    errors: list[float] = []
    for i, t in enumerate(times):
        delay = t0 + float(t) - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        sent = hand.set_targets(des.target_mm[i], clip=True)
        if log_action is not None:
            log_action(sent, time.monotonic())  # µm, as the recorder's log_action takes them
        st = hand.latest(m.JointState)
        if st is not None and i > 0:
            errors.append(float(np.mean(np.abs(np.asarray(st.position_um) - np.asarray(st.target_um)))) / 1000.0)
        if on_progress is not None and (i % 10 == 0 or i == len(times) - 1):
            on_progress(ReplayProgress("play", time.monotonic() - t0, (i + 1) / len(times)))
    return ReplayReport(
        des.source,
        len(times),
        ramp_s,
        time.monotonic() - t0,
        float(times[-1]) * speed,
        float(np.mean(errors)) if errors else float("nan"),
    )
