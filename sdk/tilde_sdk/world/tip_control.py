"""What every scripted expert shares: its settings' base (the rest pose, how to build the expert),
fingertip targets from its phase machine, moved at a bounded Cartesian speed like an operator's hand,
converted to joints within reach, with stall detection; and one episode in the world without boards
(`run_in_world`)."""

from __future__ import annotations

import math
import threading
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np
import numpy.typing as npt

from ..hand.geometry import N_FINGERS
from ..hand.kinematics import HandKinematics
from ..hand.limits import DEFAULT_LIMITS_MM
from .world import World

F64 = npt.NDArray[np.float64]
# The most time one call may move for. A caller starved for 0.1-0.2 s (a loaded host's GIL) would
# otherwise jump the sliders several mm at once: a hand does not teleport, it falls behind.
MAX_CALL_DT_S = 0.05
# Experts decide at this fixed period whatever their caller's rate (the board-less recordings' 40 Hz).
# Asked at the scripted operator's ~200 Hz against a world that steps at 50 Hz, the phase machine
# re-decided on block states that had not moved since its last call and realigned and replanned about
# twice as often (docs/runs.md), so the rig's demonstrations pushed differently from the suite's.
DECIDE_S = 0.025


TaskT = TypeVar("TaskT")
ExpertT_co = TypeVar("ExpertT_co", bound="TipPathExpert", covariant=True)


@dataclass(frozen=True)
class ExpertConfig(ABC, Generic[ExpertT_co]):
    """What every expert's settings share (each task's config, a frozen dataclass, adds its own
    ranges): the rest pose its episodes start and end at, and `make`, which builds the expert."""

    # The rest pose: each fingertip this far outward from its home, at this height (hand z, mm).
    rest_out_mm: float = 8.0
    rest_z_mm: float = -45.0

    def rest_joints(self, kinematics: HandKinematics | None = None) -> F64:
        """The rest pose (12 joint travels, mm): fingertips out from home, above the table."""
        kin = kinematics if kinematics is not None else HandKinematics()
        home = kin.home()
        tips = home.copy()
        tips[:, :2] += self.rest_out_mm * home[:, :2] / np.linalg.norm(home[:, :2], axis=1, keepdims=True)
        tips[:, 2] = self.rest_z_mm
        return kin.ik(tips).reshape(3 * N_FINGERS)

    @abstractmethod
    def make(self, world: World, rng: np.random.Generator, start_joints_mm: npt.ArrayLike | None = None) -> ExpertT_co:
        """The expert of one episode in `world` (after its reset), its draws from `rng`, starting from
        `start_joints_mm` (None: the rest pose)."""


class TipPathExpert(ABC):
    """Subclasses implement `_desired(t, dt)` -> (target fingertips (4, 3) mm, speed mm/s), which
    also advances their phases, and `_ik(tips)` -> joints within the board's limits or None (or a
    `_move_to` of their own); their __init__ calls `_bind` first, then sets `_cmd` (the commanded
    tips from the start pose), `_joints` and `phase` ("hold" when done). Thread-safe: the
    operator's thread calls `joints` while the world steps in another."""

    world: World
    kin: HandKinematics
    limits: tuple[float, float]  # the board's target limits: the firmware clips beyond them
    tip_r: float  # fingertip radius, mm
    phase: str
    _cmd: F64  # the commanded fingertips (4, 3), rate-limited
    _joints: F64  # their joints (12,)
    _stalled_s: float
    _t0: float | None  # the first call's time: decisions fall at _t0 + k * DECIDE_S
    _ticks: int  # decisions taken after the first
    _lock: threading.Lock

    def _bind(self, world: World, task_type: type[TaskT]) -> TaskT:
        """What every expert's __init__ begins with: the world's task, checked to be a `task_type`
        (returned), the world, its kinematics, the limits, the tip radius and a fresh run state."""
        task = world.task
        if not isinstance(task, task_type):
            raise TypeError(f"{type(self).__name__} needs a {task_type.__name__} world, got {type(task).__name__}")
        self.world, self.kin = world, world.kinematics
        self.limits = DEFAULT_LIMITS_MM
        self.tip_r = world.config.tip.radius_mm
        self._stalled_s = 0.0
        self._t0, self._ticks = None, 0
        self._lock = threading.Lock()
        return task

    @abstractmethod
    def _desired(self, t: float, dt: float) -> tuple[F64, float]: ...

    def _ik(self, tips: F64) -> F64 | None:
        """Joints for `tips` within the board's limits, or None: what the default `_move_to` uses."""
        raise NotImplementedError(f"{type(self).__name__} needs _ik, or a _move_to of its own")

    def joints(self, t: float) -> F64:
        """The 12 joint travels (mm) to command at `t` s since the episode started: the latest
        decision's (one every DECIDE_S; a caller late by more than MAX_CALL_DT_S skips the decisions
        it missed, so the hand falls behind rather than jumps)."""
        with self._lock:
            if self._t0 is None:
                self._t0 = t
                self._decide(t, 0.0)
                return self._joints.copy()
            due = math.floor((t - self._t0) / DECIDE_S + 1e-6)
            self._ticks = max(self._ticks, due - round(MAX_CALL_DT_S / DECIDE_S))
            while self._ticks < due:
                self._ticks += 1
                self._decide(self._t0 + self._ticks * DECIDE_S, DECIDE_S)
            return self._joints.copy()

    def _decide(self, t: float, dt: float) -> None:
        """One decision: the phase machine's target, approached for `dt` at its speed; stall check."""
        desired, speed = self._desired(t, dt)
        step = desired - self._cmd
        dist = np.linalg.norm(step, axis=-1, keepdims=True)
        scale = np.minimum(1.0, speed * dt / np.maximum(dist, 1e-9))
        before = self._cmd
        self._move_to(self._cmd + step * scale)
        # Stalled: the target is still away but reach lets the tips move no further.
        moved = float(np.max(np.linalg.norm(self._cmd - before, axis=-1)))
        if dt > 0.0 and float(np.max(dist)) > 0.5 and moved < 0.02 * speed * dt:
            self._stalled_s += dt
        elif dt > 0.0:
            self._stalled_s = 0.0

    def pose(self, t: float) -> list[float]:
        """`joints(t)` as a list: a `ScriptedOperator` pose."""
        return [float(v) for v in self.joints(t)]

    @property
    def done(self) -> bool:
        return self.phase == "hold"

    def _move_to(self, tips: F64) -> None:
        """Command `tips`, or as far towards them from the last command as reach allows."""
        for frac in (1.0, 0.5, 0.25, 0.1):
            cand = self._cmd + frac * (tips - self._cmd)
            j = self._ik(cand)
            if j is not None:
                self._joints, self._cmd = j.reshape(3 * N_FINGERS), cand
                return


E = TypeVar("E", bound=TipPathExpert)
# (world, rng, start joints) -> the expert of one episode: an ExpertConfig's `make`.
ExpertFactory = Callable[[World, np.random.Generator, F64], TipPathExpert]


def run_in_world(
    world: World,
    rng: np.random.Generator,
    config: ExpertConfig[E],
    duration_s: float,
    dt: float = 0.02,
    joint_speed_mm_s: float = 28.0,
) -> tuple[bool, E]:
    """One episode without boards: reset the world from `rng` with the hand at the expert's rest pose,
    build the expert (`config.make`), run it for `duration_s` with the joints rate-limited like the
    DeltaHand's actuators. Returns (the task's success at the end, the expert)."""
    start = config.rest_joints(world.kinematics)
    world.reset(rng, joints_mm=start)
    expert = config.make(world, rng, start.copy())
    joints = start.copy()
    for k in range(max(1, round(duration_s / dt))):
        want = expert.joints(k * dt)
        joints += np.clip(want - joints, -joint_speed_mm_s * dt, joint_speed_mm_s * dt)
        world.set_joints(joints)
        world.step(dt)
    return world.success(), expert


__all__ = ["DECIDE_S", "MAX_CALL_DT_S", "ExpertConfig", "ExpertFactory", "TipPathExpert", "run_in_world"]
