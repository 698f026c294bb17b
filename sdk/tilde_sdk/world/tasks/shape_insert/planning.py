"""The Shape Insert expert's geometry and plan: where its pinches touch the flower, how a fingertip
goes round it, which joints reach, and the plan drawn from the reset state (the hand-over point, the
turn, its schedule, the placing pair). The phase machine that carries the plan out: expert.py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt

from ....hand.geometry import N_FINGERS
from ...tip_control import TipPathExpert
from .flower import FlowerSpec, wrap_angle
from .task import ShapeInsert

F64 = npt.NDArray[np.float64]
CARRIER = (0, 3)  # the first pinch: fingers 0 (hand +y side) and 3 (-y), across the block's y axis
# The second pinch, across a diagonal: (first finger, second finger) -> the nominal grasp axis (the
# world angle from the block's centre to the first finger's tip). Both reach the hole; (0, 3) does not.
PLACERS: dict[tuple[int, int], float] = {(1, 3): math.radians(40.0), (0, 2): math.radians(140.0)}
TURN_MODES = ("turn-first", "turn-carrying", "turn-midway")
# Where a carry settles, plans keep both pinching tips in reach with this margin (centre, axis) for the
# closed loop's corrections.
PLAN_SLACK_MM = 1.0
PLAN_SLACK_DEG = 3.0


class PlanSettings(Protocol):
    """What the plan reads of the expert's settings (ShapeInsertExpertConfig, expert.py)."""

    @property
    def placers(self) -> tuple[tuple[int, int], ...]: ...
    @property
    def placer_window_deg(self) -> float: ...
    @property
    def final_axis_deg(self) -> float: ...
    @property
    def turn_modes(self) -> tuple[str, ...]: ...
    @property
    def long_way_p(self) -> float: ...


@dataclass(frozen=True)
class TurnPlan:
    """The episode's plan. The first pinch (CARRIER) turns the block by `turn_rad` (to the hole's yaw
    plus k periods) on `schedule` while carrying it to the hand-over point, its grasp axis (the world
    angle from the block's centre to finger 0's tip) ending at `final_axis_rad`; the second pinch
    (`placer`, at `placer_axis_rad`) takes it over the hole and lets go."""

    turn_rad: float
    schedule: str
    final_axis_rad: float
    midway: float
    placer: tuple[int, int]
    placer_axis_rad: float

    @property
    def name(self) -> str:
        turn = "ccw" if self.turn_rad >= 0.0 else "cw"
        return f"{turn}-{self.schedule}>pair-{self.placer[0]}-{self.placer[1]}"


class PinchPlanner(TipPathExpert):
    """The geometry and the plan of ShapeInsertExpert (its base): the episode's draws and plan are
    set by ShapeInsertExpert.__init__."""

    task: ShapeInsert
    flower: FlowerSpec
    c: PlanSettings
    _rng: np.random.Generator
    grasp_z: float  # the pinching tips' height, hand z
    squeeze: float  # pinch targets this far inside the outline
    gap: float  # off the outline before squeezing, after letting go
    bow: float  # the carry path's sideways bow (signed)
    swing: float  # the side to go round the block where both are as near
    pinch: int  # 0: the carrier's pinch, 1: the placer's
    _rest_tips: F64
    hole: F64
    d_carry: F64  # unit vector from the block's start toward the hole
    stage: F64  # the hand-over point
    _final_axes: list[float]
    _placers: list[tuple[tuple[int, int], float]]

    # ---- geometry ---------------------------------------------------------------------------
    def _block(self) -> tuple[F64, float]:
        with self.world.lock:
            pos, yaw, _ = self.task.block_pose()
        return pos[:2].copy(), yaw

    def _touch(self, yaw: float, angle: float) -> float:
        """How far from the block's centre a fingertip's centre touches its side, along world `angle`."""
        return float(self.flower.radial_mm(angle - yaw, self.tip_r))

    def _pinch_tips(self, centre: F64, yaw: float, axis: float, inset: float) -> F64:
        """(2, 3) tips of a pinch's two fingers across `axis`, `inset` mm inside touching (negative: off it)."""
        out = []
        for a in (axis, axis + math.pi):
            r = self._touch(yaw, a) - inset
            out.append((centre[0] + r * math.cos(a), centre[1] + r * math.sin(a), self.grasp_z))
        return np.array(out)

    def _around(self, p: F64, target: F64, centre: F64, yaw: float) -> F64:
        """The next point (2,) from `p` toward `target` that keeps a tip clear of the block: straight
        where that is clear, else along its outline (the side nearer the target, or the episode's)."""
        clear = self.tip_r + 1.5
        to = target - p
        L = float(np.linalg.norm(to))
        if L < 1e-6:
            return target
        u = to / L
        rel = p - centre
        g = rel / max(float(np.linalg.norm(rel)), 1e-9)  # outward (the outline is star-shaped)
        here = float(self.flower.sdf_mm(p, centre, yaw))
        tang = np.array([-g[1], g[0]])
        along = float(tang @ u)
        sign = self.swing if abs(along) < 0.2 else math.copysign(1.0, along)
        if here < clear - 0.5 and float(to @ g) < L - 1e-6:  # too close and not heading out: out first
            out: F64 = p + (clear + 0.5 - here) * g + 1.0 * sign * tang
            return out
        ahead = p + u * np.linspace(0.0, min(L, 6.0), 7)[:, None]
        if float(np.min(self.flower.sdf_mm(ahead, centre, yaw))) >= clear:
            return target
        step: F64 = p + 4.0 * sign * tang + max(0.0, clear + 0.5 - here) * g
        return step

    def _tips_with(self, fingers: tuple[int, int], pair: F64, others: F64 | None = None) -> F64:
        tips = (self._rest_tips if others is None else others).copy()
        tips[list(fingers)] = pair
        return tips

    # ---- the plan ---------------------------------------------------------------------------
    def _reference(self, start: F64, aim: F64, p_move: float) -> F64:
        """The carry reference's block centre at progress `p_move` (a path that may bow sideways)."""
        d = aim - start
        n = np.array([-d[1], d[0]]) / max(float(np.linalg.norm(d)), 1e-9)
        bow = self.bow if self.pinch == 0 else 0.0
        out: F64 = start + p_move * d + bow * math.sin(math.pi * p_move) * n
        return out

    @staticmethod
    def _progress_path(schedule: str, midway: float, k: int = 10) -> list[tuple[float, float]]:
        """Samples (p_move, p_turn) along a schedule."""
        s = [float(v) for v in np.linspace(0.0, 1.0, k + 1)]
        if schedule == "turn-first":
            return [(0.0, v) for v in s] + [(v, 1.0) for v in s]
        if schedule == "turn-carrying":
            return [(v, v) for v in s]
        m = midway
        return [(m * v, 0.0) for v in s] + [(m, v) for v in s] + [(m + (1.0 - m) * v, 1.0) for v in s]

    def _stage_distance(self, margin: float) -> float:
        """The nearest distance short of the hole (along the carry) where the aligned block rests flat
        with `margin` to spare."""
        for dist in np.arange(2.0, 3.0 * self.flower.outer_radius_mm, 0.5):
            xy = self.hole - float(dist) * self.d_carry
            if self.task.support_margin_mm(xy, self.task.hole_yaw) >= margin:
                return float(dist)
        return 3.0 * self.flower.outer_radius_mm

    def _reach_ok(self, tips: F64) -> npt.NDArray[np.bool_]:
        """(..., 4, 3) fingertip sets -> (...,): every joint within the board's target limits."""
        lo, hi = self.limits
        ok = np.ones(tips.shape[:-2], dtype=bool)
        for f, fk in enumerate(self.kin.fingers):
            t, _ = fk.solve(tips[..., f, :] - fk.centre)
            ok &= np.all(np.isfinite(t) & (t >= lo - 1e-9) & (t <= hi + 1e-9), axis=-1)
        return ok

    def _symmetry_lines(self, near: float, within_deg: float) -> list[float]:
        """World angles of the flower's symmetry lines (apex or notch directions) at the hole's yaw, within
        `within_deg` of `near`: where a pinch pushes through the centre."""
        step = math.pi / self.flower.petals
        lines = [self.task.hole_yaw + k * step for k in range(2 * self.flower.petals)]
        return sorted(
            near + wrap_angle(a - near) for a in lines if abs(math.degrees(wrap_angle(a - near))) <= within_deg + 1e-9
        )

    def _choose_stage(
        self, nearest: float, pick: float
    ) -> tuple[float, list[float], list[tuple[tuple[int, int], float]]]:
        """(distance short of the hole, the carrier's final axes in reach there, the placers (pair, axis)
        that reach from there to the hole) of the hand-over point. Of the distances from `nearest` (where
        the block still rests flat) back, those where the carrier and a placer both reach with the
        closed loop's margins form a run; the point sits at `pick` (0..1) along its middle half, away
        from both ends (the carrier's reach ends toward the hole, the placers' away from it)."""
        c = self.c
        goal = self.task.hole_yaw  # any of its symmetric orientations: the same contacts
        axes = self._symmetry_lines(math.pi / 2.0, c.final_axis_deg)
        placer_axes = [
            (pair, a) for pair in c.placers for a in self._symmetry_lines(PLACERS[pair], c.placer_window_deg)
        ]
        twist = np.radians([-6.0, 6.0, -6.0, 6.0])  # the placer turns the last few degrees
        Stage = tuple[float, list[float], list[tuple[tuple[int, int], float]]]
        runs: list[list[Stage]] = [[]]
        for dist in nearest + np.arange(0.0, 15.01, 0.5):
            stage = self.hole - float(dist) * self.d_carry
            one = (stage[None], np.array([goal]))
            ok_axes = [a for a in axes if self._pinches_ok(CARRIER, *one, np.array([a]), slack=True)]
            xy = np.array([stage, stage, self.hole, self.hole])
            placers = [
                (pair, a) for pair, a in placer_axes if self._pinches_ok(pair, xy, goal + twist, a + twist, slack=True)
            ]
            if ok_axes and placers:
                runs[-1].append((float(dist), ok_axes, placers))
            elif runs[-1]:
                runs.append([])
        run = max(runs, key=len)
        if not run:  # nothing reaches well: the nearest flat rest, and try anyway
            return nearest, axes or [math.pi / 2.0], placer_axes or [(c.placers[0], PLACERS[c.placers[0]])]
        i = round((0.25 + 0.5 * pick) * (len(run) - 1))
        return run[i]

    def _pinches_ok(self, fingers: tuple[int, int], xy: F64, yaw: F64, axis: F64, slack: bool = False) -> bool:
        """Pinches at every (xy (K, 2), yaw (K,), axis (K,)) stay in reach, squeezed a mm deeper and
        opened to the gap; with `slack`, also with the centre +-PLAN_SLACK_MM off and the axis
        +-PLAN_SLACK_DEG (where a carry settles, the closed loop's corrections add up)."""
        d = PLAN_SLACK_MM if slack else 0.0
        shifts = np.array([(0.0, 0.0), (d, 0.0), (-d, 0.0), (0.0, d), (0.0, -d)])
        twists = np.radians([0.0, PLAN_SLACK_DEG, -PLAN_SLACK_DEG] if slack else [0.0])
        insets = np.array([self.squeeze + 1.0, -self.gap])
        full = (len(xy), len(shifts), len(twists), len(insets))  # (sample, shift, twist, inset)
        c = np.broadcast_to(xy[:, None, None, None, :] + shifts[None, :, None, None, :], (*full, 2))
        a = np.broadcast_to(axis[:, None, None, None] + twists[None, None, :, None], full)
        y = np.broadcast_to(yaw[:, None, None, None], full)
        tips = np.broadcast_to(self._rest_tips, (*full, N_FINGERS, 3)).copy()
        for k, off in enumerate((0.0, math.pi)):
            ang = a + off
            r = self.flower.radial_mm(ang - y, self.tip_r) - insets[None, None, None, :]
            tips[..., fingers[k], 0] = c[..., 0] + r * np.cos(ang)
            tips[..., fingers[k], 1] = c[..., 1] + r * np.sin(ang)
            tips[..., fingers[k], 2] = self.grasp_z
        return bool(np.all(self._reach_ok(tips)))

    def _carry_ok(self, turn: float, schedule: str, final_axis: float, midway: float, start: F64, yaw: float) -> bool:
        path = self._progress_path(schedule, midway)
        pm = np.array([p for p, _ in path])
        pt = np.array([q for _, q in path])
        xy = np.array([self._reference(start, self.stage, float(v)) for v in pm])
        yaws, axes = yaw + turn * pt, final_axis - turn + turn * pt
        return self._pinches_ok(CARRIER, xy, yaws, axes) and self._pinches_ok(
            CARRIER, xy[-1:], yaws[-1:], axes[-1:], slack=True
        )

    def _plan(self, start: F64, yaw: float, midway: float) -> TurnPlan:
        """Draw the turn's direction (the short way, or the long way where it reaches, with long_way_p),
        its schedule and the carrier's final axis (the most central of those in reach all along), and
        the placer (a diagonal pair that reaches from the hand-over point to the hole)."""
        c = self.c
        e = self.task.yaw_error(yaw)
        ways = [e, e - math.copysign(self.flower.period_rad, e)]
        axes = self._final_axes
        options: list[list[tuple[float, str, float]]] = []
        for turn in ways:
            per_way = []
            for schedule in c.turn_modes:
                ok = [a for a in axes if self._carry_ok(turn, schedule, a, midway, start, yaw)]
                if ok:
                    per_way.append((turn, schedule, ok[len(ok) // 2]))  # the middle: most margin either way
            options.append(per_way)
        short, long = options
        if long and (not short or self._rng.uniform() < c.long_way_p):
            turn, schedule, axis = long[int(self._rng.integers(len(long)))]
        elif short:
            turn, schedule, axis = short[int(self._rng.integers(len(short)))]
        else:  # nothing reaches all along: the short way, turning first, and let reach clip it
            turn, schedule, axis = e, "turn-first", axes[len(axes) // 2]
        placer, placer_axis = self._placers[int(self._rng.integers(len(self._placers)))]
        return TurnPlan(turn, schedule, axis, midway, placer, placer_axis)


__all__ = ["CARRIER", "PLACERS", "TURN_MODES", "PinchPlanner", "PlanSettings", "TurnPlan"]
