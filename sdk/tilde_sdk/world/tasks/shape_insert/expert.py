"""The Shape Insert scripted expert: its settings (`ShapeInsertExpertConfig`) and its phase machine
(`ShapeInsertExpert`; the geometry and the plan it carries out: planning.py).

Pinch, turn and carry; hand over; place
---------------------------------------
A pushed flower turns unpredictably (round petals under a round tip), and no finger can push a block
at x < -20 from behind or reach round one at the hand centre, so the expert grips it between two tips
(rubber, friction 1.0; 2-3 mm of squeeze on the 0.4 N/mm coupling, ~1 N) and moves them as one. Each
finger reaches a rounded triangle toward the hand centre: fingers 0 and 3 (the -x side) can pinch the
block across the y axis from its start to a few mm short of the hole but not at it; the diagonal pairs
(1, 3) and (0, 2) reach the hole but not the start. So:
1. plan (from the reset state): the hand-over point short of the hole, where the aligned block still
   rests flat (its centre inside the hull of what stands on the board: `support_margin_mm`) and both
   pinches reach with margin (drawn along that stretch); the turn (to the nearest symmetric orientation
   of the hole, or the other way round where that reaches too: `long_way_p`), the turn schedule
   ("turn-first", "turn-carrying", "turn-midway") and the placing pair, drawn among those that keep the
   tips in reach along the whole carry. Pinches grip across a symmetry line of the flower (apex to notch,
   or apex to apex), where the squeeze pushes through the centre and the block does not creep round.
2. carrier (0, 3): approach round the block at grasp height (3-4.5 mm below its top), squeeze, then
   carry and turn it to the hand-over point: a reference pose moves at a bounded speed and turn rate and
   each tick the grasp follows it plus a proportional and bounded integral correction on the measured
   block pose (closed loop on the world's state: slip and compliance are taken out); settle (0.4 mm,
   1.5°, or a timeout), let go.
3. placer (1, 3) or (0, 2): the same onto the hole's centre, turning the last few degrees, then let
   go: the block drops in. If it did not (`check`), squeeze again where it is and settle once more
   (`max_regrasps`).
4. back off, then go to the rest pose (the config's rest_joints).
Noise per episode: grasp height, squeeze, gap, speeds, turn rate, start delay, a sideways bow of the
carry path, where the hand-over falls, the turn's schedule and midpoint; modes (`mode_name`, e.g.
"ccw-turn-midway>pair-1-3"): turn direction x schedule x placing pair. Fingertip paths are rate-limited
in Cartesian space and converted with `HandKinematics.ik` inside the board's target limits (1-19 mm);
a finger at the edge of its reach slides along it instead of stopping.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from ....hand.geometry import N_FINGERS
from ....hand.kinematics import UnreachableError
from ...tip_control import ExpertConfig
from ...world import World
from .flower import wrap_angle, wrap_period
from .planning import CARRIER, PLACERS, TURN_MODES, PinchPlanner
from .task import ShapeInsert

F64 = npt.NDArray[np.float64]
STALL_S = 0.3  # a target out of reach this long: the phase gives up on it
PHASE_TIMEOUT_S = 1.0  # a release or retreat that has not got there by now (a tip sliding along its reach)
# A finger that cannot step toward its target tries the step turned by these (see _move_to).
SLIDE_TURNS_RAD = tuple(math.radians(a) for a in (0.0, 30.0, -30.0, 60.0, -60.0, 90.0, -90.0))


@dataclass(frozen=True)
class ShapeInsertExpertConfig(ExpertConfig["ShapeInsertExpert"]):
    """Ranges (lo, hi) are drawn uniformly once per episode. Heights: the tips' centres this far below
    the block's top (on the board: the board's depth plus the block's height above the table). The
    episodes start and end at ExpertConfig's rest pose (`rest_out_mm`, `rest_z_mm`)."""

    grasp_below_top_mm: tuple[float, float] = (3.0, 4.5)
    squeeze_mm: tuple[float, float] = (2.0, 3.0)  # pinch targets inside the outline: 0.8-1.2 N each (0.4 N/mm)
    gap_mm: tuple[float, float] = (3.0, 4.5)  # off the outline before squeezing, after letting go
    approach_speed_mm_s: tuple[float, float] = (35.0, 45.0)
    carry_speed_mm_s: tuple[float, float] = (14.0, 20.0)
    turn_speed_deg_s: tuple[float, float] = (45.0, 70.0)
    # The first pinch hands over short of the hole where the block, aligned, still rests flat on the
    # board (its centre at least this far inside the hull of what stands on the board:
    # ShapeInsert.support_margin_mm) and both pinches reach; where along that stretch is drawn.
    stage_support_mm: float = 2.0
    bow_mm: tuple[float, float] = (0.0, 2.0)  # the carry path bows sideways by up to this (either side)
    start_delay_s: tuple[float, float] = (0.0, 0.3)
    midway: tuple[float, float] = (0.3, 0.5)  # "turn-midway": how far along the carry the turn happens
    # Both pinches grip across a symmetry line of the flower (apex to notch, or apex to apex): a squeeze
    # there pushes through the centre, so the block does not creep round in the grasp. The carrier's
    # line at the hand-over within `final_axis_deg` of the y axis, the placer's within
    # `placer_window_deg` of its nominal diagonal.
    placer_window_deg: float = 20.0
    long_way_p: float = 0.5  # where both ways round reach, the chance of the longer one
    turn_modes: tuple[str, ...] = TURN_MODES
    placers: tuple[tuple[int, int], ...] = tuple(PLACERS)
    final_axis_deg: float = 12.0
    settle_xy_mm: float = 0.4  # a carry ends with the block's centre within this of its aim...
    settle_yaw_deg: float = 1.5  # ...and its yaw within this of the hole's (modulo the symmetry)...
    settle_timeout_s: float = 0.8  # ...or this long after the reference got there
    check_s: float = 0.3  # after letting go over the hole: wait this long, then check it dropped
    max_regrasps: int = 2  # it did not: squeeze again where it is and settle once more, this often
    retreat_mm: float = 6.0
    home_after: bool = True

    def __post_init__(self) -> None:
        ranges = (
            "grasp_below_top_mm",
            "squeeze_mm",
            "gap_mm",
            "approach_speed_mm_s",
            "carry_speed_mm_s",
            "turn_speed_deg_s",
            "bow_mm",
            "start_delay_s",
            "midway",
        )
        for f in ranges:
            lo, hi = getattr(self, f)
            if not 0.0 <= lo <= hi:
                raise ValueError(f"{f}: need 0 <= lo <= hi, got {(lo, hi)}")
        if not 0.0 <= self.placer_window_deg <= 45.0:
            raise ValueError(f"placer_window_deg must lie in [0, 45], got {self.placer_window_deg}")
        for f in ("approach_speed_mm_s", "carry_speed_mm_s", "turn_speed_deg_s", "squeeze_mm", "gap_mm"):
            if getattr(self, f)[0] <= 0.0:
                raise ValueError(f"{f}: must be > 0")
        if self.midway[1] >= 1.0:
            raise ValueError("midway must lie inside (0, 1)")
        if not 0.0 <= self.long_way_p <= 1.0:
            raise ValueError(f"long_way_p must be a probability, got {self.long_way_p}")
        if not self.turn_modes or set(self.turn_modes) - set(TURN_MODES):
            raise ValueError(f"turn_modes must be a non-empty subset of {TURN_MODES}, got {self.turn_modes}")
        if not self.placers or set(self.placers) - set(PLACERS):
            raise ValueError(f"placers must be a non-empty subset of {tuple(PLACERS)}, got {self.placers}")
        if self.final_axis_deg < 0.0 or self.settle_xy_mm <= 0.0 or self.settle_yaw_deg <= 0.0:
            raise ValueError("final_axis_deg >= 0, settle tolerances > 0")
        if self.stage_support_mm < 0.0:
            raise ValueError("stage_support_mm >= 0")
        if self.max_regrasps < 0 or self.retreat_mm < 0.0 or self.settle_timeout_s <= 0.0 or self.check_s < 0.0:
            raise ValueError("max_regrasps >= 0, retreat_mm >= 0, settle_timeout_s > 0, check_s >= 0")

    def make(
        self, world: World, rng: np.random.Generator, start_joints_mm: npt.ArrayLike | None = None
    ) -> ShapeInsertExpert:
        return ShapeInsertExpert(world, rng, self, start_joints_mm)


@dataclass
class _Grip:
    """A pinch while it holds: where the block sat in it when gripped, and the grasp now."""

    fingers: tuple[int, int]
    axis: float  # world angle from the block's centre to the first finger's tip
    start: F64 = field(default_factory=lambda: np.zeros(2))  # block centre when gripped
    aim: F64 = field(default_factory=lambda: np.zeros(2))  # where the carry takes it
    yaw0: float = 0.0  # block yaw when gripped
    beta: float = 0.0  # block yaw minus grasp axis (constant while it holds)
    r0: float = 0.0  # the first and second finger's distances from the grasp centre
    r1: float = 0.0
    turn: float = 0.0  # the turn to make
    centre_now: F64 = field(default_factory=lambda: np.zeros(2))
    axis_now: float = 0.0


class ShapeInsertExpert(PinchPlanner):
    """The Shape Insert demonstrator for one episode. Build it after `world.reset`; call `joints(t)` (or
    `pose(t)`, the same as a list, for `ScriptedOperator.play`) with time since the episode started.
    Thread-safe: the operator's thread calls it while the world steps in another.

    Phases: wait, approach, squeeze, carry, release (the first pinch, to the hand-over point), then
    approach, squeeze, carry, release, check (the second pinch, over the hole; back to squeeze when the
    block did not drop), retreat, home, hold. `pinch` is 0 or 1: which pinch the phase belongs to."""

    c: ShapeInsertExpertConfig

    def __init__(
        self,
        world: World,
        rng: np.random.Generator,
        config: ShapeInsertExpertConfig | None = None,
        start_joints_mm: npt.ArrayLike | None = None,
    ) -> None:
        self.task = task = self._bind(world, ShapeInsert)
        self.flower = task.flower
        self.c = c = config if config is not None else ShapeInsertExpertConfig()
        self._rng = rng

        def u(r: tuple[float, float]) -> float:
            return float(rng.uniform(*r))

        top = task.depth_mm + self.flower.block_height_mm - world.palm_height_mm  # the block's top, hand z
        self.grasp_z = top - u(c.grasp_below_top_mm)
        self.squeeze = u(c.squeeze_mm)
        self.gap = u(c.gap_mm)
        self.approach_speed = u(c.approach_speed_mm_s)
        self.carry_speed = u(c.carry_speed_mm_s)
        self.turn_speed = math.radians(u(c.turn_speed_deg_s))
        stage_pick = float(rng.uniform())
        self.bow = u(c.bow_mm) * float(rng.choice([-1.0, 1.0]))
        self.delay = u(c.start_delay_s)
        self.swing = float(rng.choice([-1.0, 1.0]))  # the side to go round the block where both are as near
        start = c.rest_joints(self.kin) if start_joints_mm is None else np.asarray(start_joints_mm, dtype=np.float64)
        self._joints: F64 = start.reshape(3 * N_FINGERS).copy()
        self._cmd: F64 = self.kin.fk(self._joints)  # the commanded fingertips (4, 3), rate-limited
        self._rest_tips: F64 = self.kin.fk(c.rest_joints(self.kin))
        self.hole: F64 = task.hole_mm.copy()
        b, yaw = self._block()
        to = self.hole - b
        self.d_carry: F64 = to / max(float(np.linalg.norm(to)), 1e-9)
        self.stage_dist, self._final_axes, self._placers = self._choose_stage(
            self._stage_distance(c.stage_support_mm), stage_pick
        )
        self.stage: F64 = self.hole - self.stage_dist * self.d_carry
        self.pinch = 0
        self.plan = self._plan(b, yaw, u(c.midway))
        self._yaw_goal = yaw + self.plan.turn_rad  # the orientation the plan turns to (hole + k periods)
        self.phase = "wait"
        self.regrasps = 0
        self._t_phase = 0.0
        self._grip = _Grip(CARRIER, self.plan.final_axis_rad - self.plan.turn_rad)
        self._p_move = 0.0  # the carry's progress: translation and rotation, 0..1 each
        self._p_turn = 0.0
        self._corr: F64 = np.zeros(3)  # integral corrections (x, y mm; yaw rad)
        self._parked: F64 = self._rest_tips.copy()  # where fingers out of the current pinch wait
        self._retreat_from: F64 = np.zeros((2, 3))
        self._flips = 0  # approach: times the way round was switched after getting stuck

    # ---- the controller ------------------------------------------------------------------------
    @property
    def mode_name(self) -> str:
        """The turn's direction and schedule, then the placing pair, e.g. 'cw-turn-first>pair-1-3'
        ('cw': clockwise seen from above)."""
        return self.plan.name

    def _move_to(self, tips: F64) -> None:
        """Command `tips`, each finger as far towards its target from its last command as reach allows
        (one finger at the edge of its reach does not hold the others back). A finger that cannot move
        toward its target at all slides along the edge of its reach instead: the step turned by up to
        90 degrees in the horizontal plane, the smallest turn that goes."""
        cmd = self._cmd.copy()
        for f in range(N_FINGERS):
            step = tips[f] - cmd[f]
            if float(np.linalg.norm(step)) < 1e-9:
                continue
            for turn in SLIDE_TURNS_RAD:
                cs, sn = math.cos(turn), math.sin(turn)
                turned = np.array([cs * step[0] - sn * step[1], sn * step[0] + cs * step[1], step[2]])
                fracs = (1.0, 0.5, 0.25, 0.1) if turn == 0.0 else (0.5, 0.25)
                frac = next((k for k in fracs if self._finger_ok(f, cmd[f] + k * turned)), None)
                if frac is not None:
                    cmd[f] = cmd[f] + frac * turned
                    break
        try:
            j = self.kin.ik(cmd)
        except UnreachableError:  # pragma: no cover - every finger was checked in reach
            return
        self._joints, self._cmd = j.reshape(3 * N_FINGERS), cmd

    def _finger_ok(self, f: int, tip: F64) -> bool:
        """Finger f's joints for `tip` within the board's target limits (the firmware clips beyond)."""
        fk = self.kin.fingers[f]
        t, _ = fk.solve(tip - fk.centre)
        lo, hi = self.limits
        return bool(np.all(np.isfinite(t) & (t >= lo - 1e-9) & (t <= hi + 1e-9)))

    def _at(self, tips: F64, tol: float = 0.3) -> bool:
        return float(np.max(np.linalg.norm(self._cmd - tips, axis=-1))) < tol

    def _go(self, phase: str, t: float) -> None:
        self.phase, self._t_phase, self._stalled_s = phase, t, 0.0

    def _turn_left(self, yaw: float) -> float:
        """The turn still to go to the plan's orientation (the hole's yaw plus the plan's periods)."""
        return wrap_angle(self._yaw_goal - yaw)

    def _pinch_fingers(self) -> tuple[int, int]:
        return CARRIER if self.pinch == 0 else self.plan.placer

    def _desired(self, t: float, dt: float) -> tuple[F64, float]:
        """(target fingertips (4, 3), speed mm/s) of the current phase; advances the phase."""
        c = self.c
        b, yaw = self._block()
        fingers = self._pinch_fingers()
        if self.phase == "wait":
            if t < self.delay:
                return self._cmd.copy(), 0.0
            self._go("approach", t)
        if self.phase == "approach":
            if self.pinch == 0:  # the axis to squeeze at: the final one less the turn still to go
                axis = self.plan.final_axis_rad - self._turn_left(yaw)
            else:
                axis = self.plan.placer_axis_rad + wrap_period(yaw - self._yaw_goal, self.flower.period_rad)
            target = self._tips_with(fingers, self._pinch_tips(b, yaw, axis, -self.gap), self._parked)
            tips = target.copy()
            for f in range(N_FINGERS):  # a straight line could cut through the block: go round it
                tips[f, :2] = self._around(self._cmd[f, :2], target[f, :2], b, yaw)
            if self._stalled_s > 2.0 * STALL_S and self._flips < 3:  # stuck on the way: the other way round
                self.swing, self._stalled_s = -self.swing, 0.0
                self._flips += 1
            if self._at(target, 0.8) or self._stalled_s > 2.0 * STALL_S:
                self._grip = _Grip(fingers, axis)
                self._flips = 0
                self._go("squeeze", t)
            return tips, self.approach_speed
        if self.phase == "squeeze":
            axis = self._grip.axis
            target = self._tips_with(fingers, self._pinch_tips(b, yaw, axis, self.squeeze), self._parked)
            if (self._at(target, 0.3) and t - self._t_phase > 0.2) or t - self._t_phase > 1.0:
                # Gripped: the block now turns and moves with the grasp. Keep where it sits in it.
                aim = self.stage if self.pinch == 0 else self.hole
                turn = self._turn_left(yaw) if self.pinch == 0 else self.task.yaw_error(yaw)
                self._grip = _Grip(
                    fingers,
                    axis,
                    start=b.copy(),
                    aim=aim.copy(),
                    yaw0=yaw,
                    beta=yaw - axis,
                    r0=self._touch(yaw, axis) - self.squeeze,
                    r1=self._touch(yaw, axis + math.pi) - self.squeeze,
                    turn=turn,
                    centre_now=b.copy(),
                    axis_now=axis,
                )
                self._p_move = self._p_turn = 0.0
                self._corr = np.zeros(3)
                self._go("carry", t)
            return target, 0.5 * self.approach_speed
        if self.phase == "carry":
            return self._carry(t, dt, b, yaw)
        if self.phase == "release":
            g = self._grip
            target = self._tips_with(fingers, self._pinch_tips(b, yaw, g.axis_now, -self.gap), self._parked)
            if self._at(target) or self._stalled_s > STALL_S or t - self._t_phase > PHASE_TIMEOUT_S:
                if self.pinch == 0:  # hand over: the carrier's fingers wait where they let go
                    self._parked = self._cmd.copy()
                    for f in set(CARRIER) - set(self.plan.placer):
                        self._parked[f] = self._rest_tips[f]  # ...but the one not placing goes to rest
                    self.pinch = 1
                    self._go("approach", t)
                else:
                    self._go("check", t)
            return target, 0.5 * self.approach_speed
        if self.phase == "check":
            if t - self._t_phase < c.check_s:
                return self._cmd.copy(), 0.0
            if self.task.success() or self.regrasps >= c.max_regrasps:
                self._retreat_from = self._cmd[list(fingers)].copy()
                self._go("retreat", t)
            else:  # it did not drop: squeeze again where it is and settle it once more
                self.regrasps += 1
                self._grip = _Grip(fingers, self._grip.axis_now + wrap_angle(yaw - self._grip.yaw0 - self._grip.turn))
                self._go("squeeze", t)
            return self._cmd.copy(), 0.0
        if self.phase == "retreat":
            tips = self._cmd.copy()
            idx = list(fingers)
            g = self._grip
            u = np.array([math.cos(g.axis_now), math.sin(g.axis_now)])
            tips[idx[0], :2] = self._retreat_from[0, :2] + c.retreat_mm * u
            tips[idx[1], :2] = self._retreat_from[1, :2] - c.retreat_mm * u
            tips[idx, 2] = c.rest_z_mm
            if self._at(tips, 0.2) or self._stalled_s > STALL_S or t - self._t_phase > PHASE_TIMEOUT_S:
                self._go("home" if c.home_after else "hold", t)
            return tips, self.approach_speed
        if self.phase == "home":
            if self._at(self._rest_tips, 0.2) or self._stalled_s > STALL_S or t - self._t_phase > 2.0 * PHASE_TIMEOUT_S:
                self._go("hold", t)
            return self._rest_tips.copy(), self.approach_speed
        return self._cmd.copy(), 0.0

    def _carry(self, t: float, dt: float, b: F64, yaw: float) -> tuple[F64, float]:
        """Move the reference along the schedule; set the grasp from it, closed loop on the block."""
        c, g, plan = self.c, self._grip, self.plan
        dist = max(float(np.linalg.norm(g.aim - g.start)), 1e-6)
        step_m = self.carry_speed * dt / dist
        step_t = self.turn_speed * dt / max(abs(g.turn), 1e-6)
        schedule = plan.schedule if self.pinch == 0 else "turn-carrying"
        if schedule == "turn-first":
            if self._p_turn < 1.0:
                self._p_turn = min(1.0, self._p_turn + step_t)
            else:
                self._p_move = min(1.0, self._p_move + step_m)
        elif schedule == "turn-carrying":
            step = min(step_m, step_t)  # both finish together
            self._p_move = min(1.0, self._p_move + step)
            self._p_turn = min(1.0, self._p_turn + step)
        elif self._p_move < plan.midway or self._p_turn >= 1.0:
            self._p_move = min(1.0, self._p_move + step_m)
        else:
            self._p_turn = min(1.0, self._p_turn + step_t)
        xy_ref = self._reference(g.start, g.aim, self._p_move)
        yaw_ref = g.yaw0 + g.turn * self._p_turn
        # Closed loop on the measured block pose: proportional plus a bounded integral, which takes out
        # slip in the grasp and the tips' compliance.
        e_xy = xy_ref - b
        e_yaw = wrap_angle(yaw_ref - yaw)
        self._corr[:2] = np.clip(self._corr[:2] + 4.0 * e_xy * dt, -3.0, 3.0)
        self._corr[2] = float(np.clip(self._corr[2] + 4.0 * e_yaw * dt, -0.25, 0.25))
        centre = xy_ref + 0.5 * e_xy + self._corr[:2]
        axis = yaw_ref - g.beta + 0.5 * e_yaw + float(self._corr[2])
        g.centre_now, g.axis_now = centre, axis
        u = np.array([math.cos(axis), math.sin(axis)])
        pair = np.array([(*(centre + g.r0 * u), self.grasp_z), (*(centre - g.r1 * u), self.grasp_z)])
        done = self._p_move >= 1.0 and self._p_turn >= 1.0
        settled = (
            float(np.linalg.norm(g.aim - b)) <= c.settle_xy_mm
            and abs(math.degrees(self.task.yaw_error(yaw))) <= c.settle_yaw_deg
        )
        late = t - self._t_phase > dist / self.carry_speed + abs(g.turn) / self.turn_speed + c.settle_timeout_s
        if done and (settled or late):
            self._go("release", t)
        return self._tips_with(g.fingers, pair, self._parked), 1.5 * self.carry_speed + 3.0


__all__ = ["ShapeInsertExpert", "ShapeInsertExpertConfig"]
