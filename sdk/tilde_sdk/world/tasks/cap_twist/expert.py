"""The Cap Twist scripted expert: a noisy, multimodal demonstrator that turns the cap by gripping its
side wall and twisting, stroke by stroke, closed loop on the cap's angle.

    expert = CapTwistExpert(world, rng)            # after world.reset(...): reads the cap and its target
    rig.operator.play(expert.pose)                 # the sliders follow; twin mode moves the DeltaHand
    # or, without boards:  world.set_joints(expert.joints(world.time)); world.step(0.02)

The cap turns on a hinge fixed to the table, so its centre is known and only its angle changes. The
fingertips (rubber spheres) grip its side wall rather than press on its top: every finger reaches the
wall at once, with room for an arc of 20-30 deg about the cap, and the grip force is set by how far
inside the wall the target lies (the coupling's 0.4 N per mm), whatever the cap's height. Friction
1.0 there turns it easily: the hinge's dry friction takes ~0.13 N at the wall of the 30 mm cap.

1. grip: the episode's fingers (a pair across the hand, 0-2 or 1-3, or all four: the modes, drawn
   per episode) go from the rest pose to a point `gap` mm off the wall, a few mm below the cap's
   top, then close radially to `depth` mm inside the wall: the compliant coupling presses with
   ~0.4 N per mm of blocked travel. Every finger uses the same angle relative to its own direction
   from the cap's centre, so the grip is a pure rotation: no net push on the hinge.
2. twist: the tips move along a circle about the cap's centre, the arc's extent (the stroke) drawn
   per episode and clipped to where every gripping finger stays in reach (the board's 1-19 mm
   target limits, with a margin). The stroke ends early once the cap is within `lead` of the target
   (read from the world each tick: closed loop), or when reach stalls it.
3. regrasp: the tips open radially to `gap` off the wall, travel back along that circle (never a
   chord, which would cut into the wall) to the next stroke's start and close again; the next
   stroke's direction is the sign of the remaining error, so an overshoot is turned back.
4. finish: once the cap is within `finish_tol` of the target after a stroke, the tips back off
   outward and the hand goes to the done pose (`home_after`: the rest pose `done_z_mm` low) and
   holds: "done" looks unlike a grip in progress and unlike the start (see the Block Slide expert on
   why that matters to a policy).

Noise (drawn per episode from the rng): grip height, depth, gap, speeds, stroke length, where the
arc is centred, the lead, start delay; a small per-stroke jitter of the stroke length. Fingertip
paths are rate-limited in Cartesian space and converted to joints with `HandKinematics.ik`; a
target out of reach is approached as far as reach allows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np
import numpy.typing as npt

from ....hand.geometry import N_FINGERS
from ....hand.kinematics import HandKinematics, UnreachableError
from ...tip_control import ExpertConfig, TipPathExpert
from ...world import World
from .task import CapTwist

F64 = npt.NDArray[np.float64]
# The fingers each mode grips with: a pair across the hand (opposite sides of the cap) or all four.
MODES: dict[str, tuple[int, ...]] = {"pair-0-2": (0, 2), "pair-1-3": (1, 3), "quad": (0, 1, 2, 3)}
REACH_MARGIN_MM = 0.4  # plans keep every joint this far inside the board's limits (the cap is off-centre, tips lag)
REACH_STEP_DEG = 0.5  # the grid the reachable arc is found on
STALL_S = 0.3  # a target out of reach this long: the phase gives up on it
ARRIVED_MM = 0.2  # the commanded tips are "there" within this
MIN_STROKE_DEG = 15.0  # a mode is drawn only where its reach holds a stroke turning the cap this far
MIN_DEPTH_MM = 0.75  # the shallowest grip tried where no mode reaches at the drawn depth (0.3 N of grip)


def _range(name: str, r: tuple[float, float], lo: float, hi: float) -> None:
    if len(r) != 2 or not all(math.isfinite(v) for v in r):
        raise ValueError(f"CapTwistExpertConfig.{name}: want a (lo, hi) pair of finite numbers, got {r!r}")
    if r[0] > r[1]:
        raise ValueError(f"CapTwistExpertConfig.{name}: lo {r[0]} > hi {r[1]}")
    if r[0] < lo or r[1] > hi:
        raise ValueError(f"CapTwistExpertConfig.{name}: {r!r} is outside [{lo}, {hi}]")


@dataclass(frozen=True)
class CapTwistExpertConfig(ExpertConfig["CapTwistExpert"]):
    """Ranges (lo, hi) are drawn uniformly once per episode. Lengths in mm, angles in degrees (the
    cap's rotation, or a tip's angle about the cap's centre), heights relative to the cap's top.
    The rest pose is Block Slide's (ExpertConfig's: each tip 8 mm out from home, 45 mm below the
    palm), at radius 38 mm, so the tips' edges (31 mm) clear the largest cap (19 mm) 3 mm off-centre
    by 9 mm."""

    # Which grips the episode may draw from (MODES' keys), each equally likely.
    modes: tuple[str, ...] = ("pair-0-2", "pair-1-3", "quad")
    grip_below_top_mm: tuple[float, float] = (2.5, 3.5)  # tip centre below the cap's top: high is most reach
    table_clear_mm: float = 1.5  # ...but the tip's bottom at least this above the table (a low cap)
    depth_mm: tuple[float, float] = (2.0, 3.0)  # grip target inside the wall: ~0.8-1.2 N of grip
    gap_mm: tuple[float, float] = (3.0, 4.5)  # off the wall when open
    stroke_deg: tuple[float, float] = (26.0, 40.0)  # the cap's turn per stroke (clipped to the tips' reach)
    stroke_jitter_deg: float = 3.0  # each stroke's length varies this much about the episode's
    arc_offset_deg: tuple[float, float] = (-4.0, 4.0)  # the arc's centre about each finger's own direction
    approach_speed_mm_s: tuple[float, float] = (30.0, 40.0)
    grip_speed_mm_s: tuple[float, float] = (15.0, 22.0)  # closing and opening
    twist_speed_mm_s: tuple[float, float] = (10.0, 16.0)  # along the arc while gripping
    lead_deg: tuple[float, float] = (0.5, 2.0)  # stop twisting this short of the target: the tips lag
    finish_tol_deg: float = 4.0  # done once within this of the target after a stroke (the task allows 10)
    start_delay_s: tuple[float, float] = (0.0, 0.3)
    max_strokes: int = 8
    retreat_mm: float = 6.0  # finishing: this far further out from the wall before going home
    home_after: bool = True  # after the retreat, back to the done pose (else hold where it ended)
    # The done pose: the rest pose with the tips this low (None: the rest pose itself). Unlike the
    # start, it tells "done" from "not begun" by the joints alone; at the start pose only the
    # stripe-on-tick does, and a policy that misread it twisted again from rest (issue 23: 7 of 15
    # failures). 5 mm lower: 5/20 -> 8/20 and 4/20 -> 5/20 on two training seeds (docs/results.md).
    done_z_mm: float | None = -50.0

    def __post_init__(self) -> None:
        if not self.modes:
            raise ValueError("CapTwistExpertConfig.modes: empty; want some of " + ", ".join(MODES))
        bad = [m for m in self.modes if m not in MODES]
        if bad:
            raise ValueError(f"CapTwistExpertConfig.modes: unknown {bad}; want some of {', '.join(MODES)}")
        _range("grip_below_top_mm", self.grip_below_top_mm, 0.5, 20.0)
        _range("depth_mm", self.depth_mm, 0.2, 8.0)
        _range("gap_mm", self.gap_mm, 0.5, 15.0)
        _range("stroke_deg", self.stroke_deg, 2.0, 90.0)
        _range("arc_offset_deg", self.arc_offset_deg, -30.0, 30.0)
        _range("lead_deg", self.lead_deg, 0.0, 10.0)
        _range("start_delay_s", self.start_delay_s, 0.0, 10.0)
        for name in ("approach_speed_mm_s", "grip_speed_mm_s", "twist_speed_mm_s"):
            _range(name, getattr(self, name), 0.5, 200.0)
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and not math.isfinite(v):
                raise ValueError(f"CapTwistExpertConfig.{f.name}: not finite ({v})")
        if self.table_clear_mm < 0.0:
            raise ValueError(f"CapTwistExpertConfig.table_clear_mm: must be >= 0, got {self.table_clear_mm}")
        if not 0.0 <= self.stroke_jitter_deg < self.stroke_deg[0]:
            raise ValueError(
                f"CapTwistExpertConfig.stroke_jitter_deg: want 0 <= jitter < the shortest stroke "
                f"({self.stroke_deg[0]}), got {self.stroke_jitter_deg}"
            )
        if not 0.0 < self.finish_tol_deg <= 30.0:
            raise ValueError(f"CapTwistExpertConfig.finish_tol_deg: want (0, 30], got {self.finish_tol_deg}")
        if self.max_strokes < 1:
            raise ValueError(f"CapTwistExpertConfig.max_strokes: want >= 1, got {self.max_strokes}")
        if self.retreat_mm < 0.0:
            raise ValueError(f"CapTwistExpertConfig.retreat_mm: must be >= 0, got {self.retreat_mm}")
        if self.done_z_mm is not None and not -60.0 <= self.done_z_mm <= -35.0:
            raise ValueError(f"CapTwistExpertConfig.done_z_mm: want -60..-35 mm or None, got {self.done_z_mm}")

    def done_joints(self, kinematics: HandKinematics | None = None) -> F64:
        """The pose the expert holds once done (12 joint travels, mm): the rest pose, done_z_mm low."""
        if self.done_z_mm is None:
            return self.rest_joints(kinematics)
        return replace(self, rest_z_mm=self.done_z_mm).rest_joints(kinematics)

    def make(
        self, world: World, rng: np.random.Generator, start_joints_mm: npt.ArrayLike | None = None
    ) -> CapTwistExpert:
        return CapTwistExpert(world, rng, self, start_joints_mm)


class CapTwistExpert(TipPathExpert):
    """The Cap Twist demonstrator for one episode. Build it after `world.reset`; call `joints(t)` (or
    `pose(t)`, the same as a list, for `ScriptedOperator.play`) with time since the episode started.
    Thread-safe: the operator's thread calls it while the world steps in another."""

    def __init__(
        self,
        world: World,
        rng: np.random.Generator,
        config: CapTwistExpertConfig | None = None,
        start_joints_mm: npt.ArrayLike | None = None,
    ) -> None:
        self.task = task = self._bind(world, CapTwist)
        self.c = c = config if config is not None else CapTwistExpertConfig()

        def u(r: tuple[float, float]) -> float:
            return float(rng.uniform(*r))

        self.grip_below_top = u(c.grip_below_top_mm)
        self.depth = u(c.depth_mm)
        self.gap = u(c.gap_mm)
        self.stroke = math.radians(u(c.stroke_deg))
        self.arc_offset = math.radians(u(c.arc_offset_deg))
        self.approach_speed = u(c.approach_speed_mm_s)
        self.grip_speed = u(c.grip_speed_mm_s)
        self.twist_speed = u(c.twist_speed_mm_s)
        self.lead = math.radians(u(c.lead_deg))
        self.delay = u(c.start_delay_s)
        self._rng = rng

        # The cap: its hinge is fixed, so centre, size and heights are constant for the episode.
        obj = task.obj
        self.centre: F64 = np.asarray(task.centre_mm, dtype=np.float64).copy()
        table_z = -world.palm_height_mm
        top_z = table_z + obj.height_mm + 0.5  # the cap body sits 0.5 mm above the table (task.py)
        self.grip_z = max(top_z - self.grip_below_top, table_z + self.tip_r + c.table_clear_mm)
        # A prism grips at the mean of its in- and circumradius (a face is ~1 mm further in, a corner
        # out: the compliant grip takes it); open, the tips clear its corners.
        wall = obj.radius_mm
        if obj.shape == "prism":
            wall *= 0.5 * (1.0 + math.cos(math.pi / obj.sides))
        self.grip_r = wall + self.tip_r - self.depth
        self.open_r = obj.radius_mm + self.tip_r + self.gap
        # The tips cannot spin (slide joints only), so a gripping tip's surface moves with its centre
        # and rolls the cap like a gear: the cap turns (wall + tip radius) / wall times the tips' angle
        # about its centre (measured: 34 deg of tips gave 49 deg of the 30 mm cap).
        self.gear = wall / (wall + self.tip_r)  # tips' angle per cap angle
        homes = self.kin.home()[:, :2] - self.centre
        self._dirs: F64 = np.arctan2(homes[:, 1], homes[:, 0])  # each finger's direction from the cap centre

        start = c.rest_joints(self.kin) if start_joints_mm is None else np.asarray(start_joints_mm, np.float64)
        self._joints: F64 = start.reshape(3 * N_FINGERS).copy()
        self._cmd: F64 = self.kin.fk(self._joints)  # the commanded fingertips (4, 3), rate-limited
        self._rest_tips: F64 = self.kin.fk(c.rest_joints(self.kin))
        self._done_tips: F64 = self.kin.fk(c.done_joints(self.kin))
        # Multimodal: the grip is drawn among the modes that reach an arc long enough to turn the cap
        # (an off-centre cap can put one finger's wall out of reach); with none, a shallower grip.
        self._mode, self._reach = self._choose_mode(rng)
        self.fingers: tuple[int, ...] = MODES[self._mode]
        self._delta = 0.0  # the gripping fingers' angle about the cap centre, relative to their own direction
        self._sign = 1.0  # the present stroke's direction (+1 counter-clockwise from above)
        self._arc: tuple[float, float] = (0.0, 0.0)  # the present stroke's (start, end) delta
        self._arc = self._next_arc(self._remaining())
        self._delta = self._arc[0]
        self.strokes = 0
        self.done_at_s: float | None = None  # when the hand was back at rest (t of joints())
        self.phase = "wait"

    # ---- geometry ---------------------------------------------------------------------------
    def _remaining(self) -> float:
        """Target minus turned (rad), read from the world."""
        with self.world.lock:
            return float(self.task.target_rad - self.task.turned_rad())

    def _ring(self, delta: float, radius: float, fingers: tuple[int, ...] | None = None) -> F64:
        """Tips (4, 3): the gripping fingers at `delta` about their own direction on a circle of
        `radius` about the cap's centre at grip height; the others at rest."""
        tips = self._rest_tips.copy()
        for f in self.fingers if fingers is None else fingers:
            a = self._dirs[f] + delta
            tips[f] = (self.centre[0] + radius * math.cos(a), self.centre[1] + radius * math.sin(a), self.grip_z)
        return tips

    def _ik(self, tips: F64, margin: float = 0.0) -> F64 | None:
        """Joints for `tips` within the board's target limits (less `margin`), or None."""
        try:
            j = self.kin.ik(tips)
        except UnreachableError:
            return None
        lo, hi = self.limits
        return j if bool(np.all((j >= lo + margin - 1e-9) & (j <= hi - margin + 1e-9))) else None

    def _reach_interval(self, fingers: tuple[int, ...]) -> tuple[float, float] | None:
        """The run of deltas (rad) where every one of `fingers` reaches both its grip and its open
        point with a margin: the one holding the arc's nominal centre, else the widest; None if none."""
        grid = np.radians(np.arange(-60.0, 60.0 + 1e-9, REACH_STEP_DEG))
        ok = [
            all(
                self._ik(self._ring(float(d), r, fingers), REACH_MARGIN_MM) is not None
                for r in (self.grip_r, self.open_r)
            )
            for d in grid
        ]
        runs: list[tuple[float, float]] = []
        i = 0
        while i < len(grid):
            if not ok[i]:
                i += 1
                continue
            j = i
            while j + 1 < len(grid) and ok[j + 1]:
                j += 1
            runs.append((float(grid[i]), float(grid[j])))
            i = j + 1
        if not runs:
            return None

        def score(r: tuple[float, float]) -> tuple[float, float]:
            return (float(r[0] <= self.arc_offset <= r[1]), r[1] - r[0])

        return max(runs, key=score)

    def _choose_mode(self, rng: np.random.Generator) -> tuple[str, tuple[float, float]]:
        """(mode, its reachable delta interval): one drawn among the configured modes whose reach
        holds a stroke of MIN_STROKE_DEG of the cap. None does: grip shallower (down to MIN_DEPTH_MM)
        and try again; still none: the drawn mode on its fingers' own lines (as far as reach goes)."""
        need = math.radians(MIN_STROKE_DEG) * self.gear
        wall = self.grip_r + self.depth - self.tip_r
        while True:
            reach = {m: self._reach_interval(MODES[m]) for m in self.c.modes}
            ok = [m for m in self.c.modes if (r := reach[m]) is not None and r[1] - r[0] >= need]
            if ok:
                m = ok[int(rng.integers(len(ok)))]
                r = reach[m]
                assert r is not None
                return m, r
            if self.depth <= MIN_DEPTH_MM:
                return self.c.modes[int(rng.integers(len(self.c.modes)))], (0.0, 0.0)
            self.depth = max(MIN_DEPTH_MM, self.depth - 0.25)
            self.grip_r = wall + self.tip_r - self.depth

    def _next_arc(self, remaining: float) -> tuple[float, float]:
        """(start, end) delta of the next stroke, in the direction of `remaining`: the episode's
        stroke (jittered) about the arc's centre, slid and clipped into reach."""
        self._sign = 1.0 if remaining >= 0.0 else -1.0
        jitter = math.radians(self.c.stroke_jitter_deg)
        turn = self.stroke + float(self._rng.uniform(-jitter, jitter))
        # A stroke longer than the rest of the turn is not needed (it ends at the target anyway):
        # centre a shorter one, less travel at the ends of reach.
        turn = min(turn, abs(remaining) + math.radians(6.0))
        length = turn * self.gear
        lo, hi = self._reach
        length = min(length, hi - lo)
        mid = min(max(self.arc_offset, lo + 0.5 * length), hi - 0.5 * length)
        a, b = mid - 0.5 * length, mid + 0.5 * length
        return (a, b) if self._sign > 0 else (b, a)

    # ---- the controller ------------------------------------------------------------------------
    @property
    def mode_name(self) -> str:
        """The episode's grip: 'pair-0-2', 'pair-1-3' or 'quad'."""
        return self._mode

    def _arrived(self, tips: F64) -> bool:
        return float(np.max(np.linalg.norm(self._cmd - tips, axis=-1))) < ARRIVED_MM

    def _along(self, goal: float, radius: float, speed: float, dt: float) -> bool:
        """Move the arc parameter toward `goal` at `speed` (mm/s along the circle); True once there."""
        step = speed * dt / radius
        self._delta += min(step, max(-step, goal - self._delta))
        return abs(goal - self._delta) < 1e-9

    def _desired(self, t: float, dt: float) -> tuple[F64, float]:
        """(target fingertips (4, 3), speed mm/s) of the current phase; advances the phase."""
        if self.phase == "wait":
            if t < self.delay:
                return self._cmd.copy(), 0.0
            self.phase = "approach"
        if self.phase == "approach":
            # From rest (38 mm out) straight to the open point: the path stays outside the cap.
            tips = self._ring(self._delta, self.open_r)
            if self._arrived(tips) or self._stalled_s > STALL_S:
                self.phase, self._stalled_s = "close", 0.0
            return tips, self.approach_speed
        if self.phase == "close":
            tips = self._ring(self._delta, self.grip_r)
            if self._arrived(tips) or self._stalled_s > STALL_S:
                self.phase, self._stalled_s = "twist", 0.0
            return tips, self.grip_speed
        if self.phase == "twist":
            remaining = self._remaining()
            at_end = self._along(self._arc[1], self.grip_r, self.twist_speed, dt)
            # Closed loop: the stroke ends once the cap (not the tips' arc) is within the lead.
            if self._sign * remaining <= self.lead or at_end or self._stalled_s > STALL_S:
                self.phase, self._stalled_s = "open", 0.0
                self.strokes += 1
            # Slightly ahead of the rate limiter along the arc, so the tips move at the twist speed.
            return self._ring(self._delta, self.grip_r), self.twist_speed * 1.5
        if self.phase == "open":
            tips = self._ring(self._delta, self.open_r)
            if self._arrived(tips) or self._stalled_s > STALL_S:
                self._stalled_s = 0.0
                remaining = self._remaining()
                if abs(remaining) <= math.radians(self.c.finish_tol_deg) or self.strokes >= self.c.max_strokes:
                    self.phase = "retreat"
                else:
                    self._arc = self._next_arc(remaining)
                    self.phase = "return"
            return tips, self.grip_speed
        if self.phase == "return":
            # Back along the open circle, never the chord: a chord of a long stroke cuts into the wall.
            there = self._along(self._arc[0], self.open_r, self.approach_speed, dt)
            tips = self._ring(self._delta, self.open_r)
            if (there and self._arrived(tips)) or self._stalled_s > STALL_S:
                self.phase, self._stalled_s = "close", 0.0
            return tips, self.approach_speed * 1.5
        if self.phase == "retreat":
            tips = self._ring(self._delta, self.open_r + self.c.retreat_mm)
            if self._arrived(tips) or self._stalled_s > STALL_S:
                self.phase = "home" if self.c.home_after else "hold"
                self._stalled_s = 0.0
                if not self.c.home_after:
                    self.done_at_s = t
            return tips, self.approach_speed
        if self.phase == "home":
            # To the done pose (the rest pose, lower): "done" looks like neither a grip nor the start.
            if self._arrived(self._done_tips) or self._stalled_s > STALL_S:
                self.phase, self.done_at_s = "hold", t
            return self._done_tips.copy(), self.approach_speed
        return self._cmd.copy(), 0.0


__all__ = ["MODES", "CapTwistExpert", "CapTwistExpertConfig"]
