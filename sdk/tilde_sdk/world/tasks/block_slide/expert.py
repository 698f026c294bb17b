"""The Block Slide scripted expert: a noisy, multimodal demonstrator that plans fingertip paths from
the task's state and gives joint travels (mm), i.e. TeleHand slider poses.

    expert = BlockSlideExpert(world, rng)          # after world.reset(...): reads the block and goal
    rig.operator.play(expert.pose)                 # the sliders follow; twin mode moves the DeltaHand
    # or, without boards:  world.set_joints(expert.joints(world.time)); world.step(0.02)

The Block Slide expert pushes the block along the line from its centre to the goal. The hand's reach
is the hard part: no fingertip can pass over the 20 mm block, and no single finger reaches every push
(a diagonal push ends beyond the pushing finger's reach), so the expert plans hand-overs.

1. plan: the push (block start to goal, progress 0..1) is covered by segments, each pushed by one
   configuration: one finger through the block's centre, or two fingers side by side across the push
   line (any two: neighbours push a face, fingers across the hand take over from the sides). A
   segment's configuration must line up at its start and push in reach to its end with a margin
   (PLAN_MARGIN_MM, for a block that turns or drifts); among those that go (nearly) furthest one is
   drawn at random (those with COMFORT_MARGIN_MM of reach to spare at the goal first), so one reset
   has several demonstrations (multimodal: which finger or pair, where the hand-over falls). Idle
   fingers park outward, clear of the block's path.
2. approach: the pushers go to a point a few mm behind the block's face (relative to the goal
   direction) at push height, below the block's top. Where the straight way would cut through the
   block they follow its outline round it, on the nearer side, or where both are as near on the
   side drawn for the episode (the two ways round the block).
3. push: each tick, the pushers' targets sit `depth` mm inside the face on the line from the block's
   *current* centre to the goal (closed loop on the world state), moved at a bounded speed. A block
   that drifts off the line is not dragged back sideways (rubber tips on its face would drag it the
   wrong way): the pushers back off and line up again (`realigns`). Over the last `slow_within_mm`
   the push slows to `final_speed_mm_s`, so where a policy that runs its chunks open loop stops
   depends little on its timing.
4. hand-over: at a segment's end (or when reach stalls the push: a new plan from the block's state,
   `replans`) the pushers back off along the line and the next segment lines up.
5. retreat: once the block's centre is within `stop_mm` of the goal, the pushers back off; then the
   hand goes back to the rest pose (`home_after`) and holds.
6. retry: back at rest with the block still more than `retry_mm` from the goal, it plans again from
   the block's state and pushes again (at most `max_retries` times). With `early_stop_p` the first
   push of an episode ends early, `early_stop_mm` from the goal, on purpose: demonstrations then show
   how to finish from where a policy that stopped short goes home and waits (a scripted correction,
   in the spirit of DART and DAgger).

Noise (drawn per episode from the rng): push height, speeds, depth, gap, pair spacing, stop distance,
start delay, a slow lateral wobble while pushing, the configuration and the way round. Fingertip paths
are rate-limited in Cartesian space, like an operator's hand, and converted to joints with
`HandKinematics.ik`; a target out of reach is approached as far as reach allows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ....hand.geometry import N_FINGERS
from ....hand.kinematics import UnreachableError
from ...tip_control import ExpertConfig, TipPathExpert
from ...world import World
from .task import BlockSlide

F64 = npt.NDArray[np.float64]
# Plans must reach this much further along the push than the nominal push target: the block turns
# and drifts off the line, so its real path needs slack.
PLAN_MARGIN_MM = 3.0
# Among the modes that push to the goal, those with this much reach to spare there (beyond the push's
# depth) are drawn first: a policy's push runs a little off the expert's, and the single-finger pushes
# with 3-4 mm to spare were where trained policies ran a joint into its limit and stuck (docs/runs.md).
COMFORT_MARGIN_MM = 6.0
MAX_REALIGNS = 2  # line-ups in one segment before it gives up and replans (a block that keeps drifting)
STALL_S = 0.3  # a target out of reach this long: the phase gives up on it (see _desired)


@dataclass(frozen=True)
class BlockSlideExpertConfig(ExpertConfig["BlockSlideExpert"]):
    """Ranges (lo, hi) are drawn uniformly once per episode. Heights are hand frame z (the table is at
    -palm height, -64 mm in the reference build; a 20 mm block's top at -44). The rest pose the
    episodes start from (ExpertConfig's, each tip 8 mm outward from its home, 45 mm below the palm) is
    clear of a block anywhere within ~10 mm of the hand centre at any yaw."""

    push_z_mm: tuple[float, float] = (-46.0, -45.0)  # tip centre 18-19 mm above the table: below the top, most reach
    approach_speed_mm_s: tuple[float, float] = (30.0, 40.0)
    push_speed_mm_s: tuple[float, float] = (12.0, 18.0)
    depth_mm: tuple[float, float] = (2.0, 3.5)  # how far inside the face the push target sits
    gap_mm: tuple[float, float] = (3.0, 5.0)  # off the face when lined up, before pushing
    pair_half_spacing_mm: tuple[float, float] = (9.0, 11.0)
    stop_mm: tuple[float, float] = (0.6, 1.4)  # block centre to goal when the push ends
    # The last few mm go slowly: a policy executes its chunks open loop (0.8 s in the demo), so
    # where it stops is the push speed times its timing error; 5 mm/s there keeps that within ~1 mm.
    final_speed_mm_s: float = 5.0
    slow_within_mm: float = 6.0  # of the stop distance
    start_delay_s: tuple[float, float] = (0.0, 0.3)
    wobble_mm: tuple[float, float] = (0.0, 1.0)  # amplitude of the slow lateral wobble while pushing
    park_out_mm: float = 20.0  # idle fingers: this far outward from their centre...
    park_z_mm: float = -45.0  # ...at this height (above the push, the tips' bottoms below the top is fine)
    retreat_mm: float = 8.0
    retreat_z_mm: float = -46.0
    home_after: bool = True  # after the retreat, go back to the rest pose (else hold where it ended)
    retry_mm: float = 2.5  # back at rest, the block further than this from the goal: push again
    max_retries: int = 2
    early_stop_p: float = 0.0  # the chance, per episode, that the first push stops early...
    early_stop_mm: tuple[float, float] = (4.5, 8.0)  # ...this far from the goal (then the retry finishes)
    align_tol_mm: float = 1.0  # the pushers are "lined up" within this of their approach point
    realign_mm: float = 2.0  # pushing, the block drifted this far off the line: line up again
    # Which push configurations the planner may draw from: "any" (single fingers and pairs: the most
    # modes), "pairs" or "singles".
    modes: str = "any"

    def make(
        self, world: World, rng: np.random.Generator, start_joints_mm: npt.ArrayLike | None = None
    ) -> BlockSlideExpert:
        return BlockSlideExpert(world, rng, self, start_joints_mm)


@dataclass(frozen=True)
class PushMode:
    """Which fingers push and where across the push line: offset (mm) along the line's left normal."""

    fingers: tuple[int, ...]
    offsets_mm: tuple[float, ...]

    @property
    def name(self) -> str:
        kind = "single" if len(self.fingers) == 1 else "pair"
        return f"{kind}-{'-'.join(str(f) for f in self.fingers)}"


class BlockSlideExpert(TipPathExpert):
    """The Block Slide demonstrator for one episode. Build it after `world.reset`; call `joints(t)` (or
    `pose(t)`, the same as a list, for `ScriptedOperator.play`) with time since the episode started.
    Thread-safe: the operator's thread calls it while the world steps in another."""

    def __init__(
        self,
        world: World,
        rng: np.random.Generator,
        config: BlockSlideExpertConfig | None = None,
        start_joints_mm: npt.ArrayLike | None = None,
    ) -> None:
        # Plans stay inside the stock board's target limits (`limits`): the firmware clips beyond them.
        self.task = task = self._bind(world, BlockSlide)
        self.c = c = config if config is not None else BlockSlideExpertConfig()

        def u(r: tuple[float, float]) -> float:
            return float(rng.uniform(*r))

        self.push_z = u(c.push_z_mm)
        self.approach_speed = u(c.approach_speed_mm_s)
        self.push_speed = u(c.push_speed_mm_s)
        self.depth = u(c.depth_mm)
        self.gap = u(c.gap_mm)
        self.half_spacing = u(c.pair_half_spacing_mm)
        self.stop = u(c.stop_mm)
        self.delay = u(c.start_delay_s)
        self.wobble = u(c.wobble_mm)
        self.wobble_hz = float(rng.uniform(0.3, 0.8))
        self.wobble_phase = float(rng.uniform(0.0, 2.0 * math.pi))
        self.swing = float(rng.choice([-1.0, 1.0]))  # the approach passes left or right of the straight line
        self.goal: F64 = task.goal_mm.copy()
        # Drawn only when enabled, so the other draws (and every seeded episode) stay as they were.
        self.early_stop: float | None = None
        if c.early_stop_p > 0.0 and rng.random() < c.early_stop_p:
            self.early_stop = u(c.early_stop_mm)
        self.retries = 0
        start = c.rest_joints(self.kin) if start_joints_mm is None else np.asarray(start_joints_mm, dtype=np.float64)
        self._cmd: F64 = self.kin.fk(start)  # the commanded fingertips (4, 3), rate-limited
        self._rest_tips: F64 = self.kin.fk(c.rest_joints(self.kin))
        self._joints: F64 = start.reshape(3 * N_FINGERS).copy()
        self.park: F64 = self._park_tips()
        self._aim_from(self._block()[0])
        self._d_push: F64 = self.d0.copy()
        self._retreat_from: F64 = np.zeros((0, 3))
        self._rng = rng
        self._replan = False
        self.replans = 0
        self.plan = self._plan(rng)
        self.segment = 0
        self.realigns = 0
        self._seg_realigns = 0
        self.phase = "wait"
        self._t_phase = 0.0

    # ---- geometry ---------------------------------------------------------------------------
    def _block(self) -> tuple[F64, float]:
        with self.world.lock:
            pos, yaw, _ = self.task.block_pose()
        return pos[:2].copy(), yaw

    def _sdf(self, p: F64, centre: F64, yaw: float) -> F64:
        """2-D signed distance (mm) of points p (..., 2) to the block's outline at `centre`, `yaw`."""
        obj = self.task.obj
        rel = p - centre
        if obj.shape != "box":  # round enough: a disc of the mean of in- and circumradius
            r = 0.5 * obj.size_mm[0] * (0.5 * (1.0 + math.cos(math.pi / obj.sides)) if obj.shape == "prism" else 1.0)
            out: F64 = np.linalg.norm(rel, axis=-1) - r
            return out
        cy, sy = math.cos(yaw), math.sin(yaw)
        local = np.stack([cy * rel[..., 0] + sy * rel[..., 1], -sy * rel[..., 0] + cy * rel[..., 1]], -1)
        q = np.abs(local) - 0.5 * np.array(obj.size_mm[:2])
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
        res: F64 = outside + np.minimum(np.max(q, axis=-1), 0.0)
        return res

    def _touch(self, centre: F64, yaw: float, d: F64, offset: float) -> float:
        """How far behind the centre (along -d, on the line offset along d's left normal) a fingertip
        just touches the block's side. 0 when the line misses the block."""
        n = np.array([-d[1], d[0]])
        s = np.linspace(0.0, 60.0, 121)
        pts = centre - s[:, None] * d + offset * n
        clear = self._sdf(pts, centre, yaw) >= self.tip_r
        if not np.any(clear):
            return 60.0
        i = int(np.argmax(clear))  # first clear sample from the centre outward
        if i == 0:
            return 0.0
        # Refine within the 0.5 mm step in one vectorised pass (a scalar bisection here made a plan
        # take ~0.3 s of GIL, stalling the rig's threads), then interpolate the crossing linearly.
        fine = np.linspace(float(s[i - 1]), float(s[i]), 33)
        v = self._sdf(centre - fine[:, None] * d + offset * n, centre, yaw) - self.tip_r
        k = int(np.argmax(v >= 0.0))
        if k == 0:
            return float(fine[0])
        a, b = float(v[k - 1]), float(v[k])
        return float(fine[k - 1] + (fine[k] - fine[k - 1]) * (-a) / max(b - a, 1e-12))

    def _push_tips(self, mode: PushMode, centre: F64, yaw: float, d: F64, behind: float, lateral: float = 0.0) -> F64:
        """Pusher tips (k, 3): `behind` mm further back than touching (negative: into the block)."""
        n = np.array([-d[1], d[0]])
        out = []
        for o in mode.offsets_mm:
            s = self._touch(centre, yaw, d, o + lateral) + behind
            xy = centre - s * d + (o + lateral) * n
            out.append((xy[0], xy[1], self.push_z))
        return np.array(out)

    def _around(self, p: F64, target: F64, centre: F64, yaw: float) -> F64:
        """The next point (2,) on the way from `p` to `target` that keeps a tip clear of the block:
        straight when that is clear, else along the block's outline (the side nearer the target;
        where both are as near, the episode's chosen side: the two ways round the block)."""
        clear = self.tip_r + 1.5
        to = target - p
        L = float(np.linalg.norm(to))
        if L < 1e-6:
            return target
        u = to / L
        ahead = p + u * min(L, 4.0)
        if float(self._sdf(ahead, centre, yaw)) >= clear:
            return target
        ex, ey = np.array([0.05, 0.0]), np.array([0.0, 0.05])  # the outline's normal by central differences
        g = np.array(
            [
                float(self._sdf(p + ex, centre, yaw) - self._sdf(p - ex, centre, yaw)),
                float(self._sdf(p + ey, centre, yaw) - self._sdf(p - ey, centre, yaw)),
            ]
        )
        g /= max(float(np.linalg.norm(g)), 1e-9)
        tang = np.array([-g[1], g[0]])
        along = float(tang @ u)
        sign = self.swing if abs(along) < 0.2 else math.copysign(1.0, along)
        out: F64 = p + 4.0 * sign * tang + max(0.0, clear + 0.5 - float(self._sdf(p, centre, yaw))) * g
        return out

    def _park_tips(self) -> F64:
        home = self.kin.home()
        out = home.copy()
        for f in range(N_FINGERS):
            radial = home[f, :2] / np.linalg.norm(home[f, :2])
            out[f, :2] = home[f, :2] + self.c.park_out_mm * radial
            out[f, 2] = self.c.park_z_mm
        return out

    def _candidates(self) -> list[PushMode]:
        w = self.half_spacing
        singles = [PushMode((f,), (0.0,)) for f in range(N_FINGERS)]
        # Any two fingers, either on the push line's left: neighbours push a face side by side, the
        # fingers across the hand take over from the sides late in a push along a diagonal.
        pairs = [PushMode((f, g), (w, -w)) for f in range(N_FINGERS) for g in range(N_FINGERS) if f != g]
        return {"any": singles + pairs, "pairs": pairs, "singles": singles}[self.c.modes]

    def _tips_for(self, mode: PushMode, pushers: F64) -> F64:
        tips = self.park.copy()
        for k, f in enumerate(mode.fingers):
            tips[f] = pushers[k]
        return tips

    def _ik(self, tips: F64) -> F64 | None:
        """Joints for `tips` within the board's target limits, or None (the board would clip them)."""
        try:
            j = self.kin.ik(tips)
        except UnreachableError:
            return None
        lo, hi = self.limits
        return j if bool(np.all((j >= lo - 1e-9) & (j <= hi + 1e-9))) else None

    def _reachable(self, tips: F64) -> bool:
        return not self.kin.workspace_check(tips) and self._ik(tips) is not None

    def _sane(self, mode: PushMode, approach: F64) -> bool:
        """Each pusher is nearer its own place on the line than the other's (no crossing over)."""
        if len(mode.fingers) == 1:
            return True
        homes = self.kin.home()[list(mode.fingers), :2]
        straight = np.linalg.norm(homes - approach[:, :2], axis=-1).sum()
        crossed = np.linalg.norm(homes[::-1] - approach[:, :2], axis=-1).sum()
        return bool(straight <= crossed)

    def _push_line(self) -> tuple[F64, float, float, F64]:
        """The block's centre and yaw, its distance to the goal and the unit vector toward the goal."""
        centre, yaw = self._block()
        d = self.goal - centre
        dist = float(np.linalg.norm(d))
        return centre, yaw, dist, d / max(dist, 1e-9)

    def _plan(self, rng: np.random.Generator, exclude: PushMode | None = None) -> list[tuple[PushMode, float]]:
        """Segments (mode, progress at which it hands over) covering the push from the block's start
        (progress 0) to the goal (1), the block's yaw kept. Each segment's mode can line up at its
        start and push in reach to its end, with a margin for a block that turns or drifts; among the
        modes that go (nearly) furthest, one at random. `exclude` may not start the plan (it stalled)."""
        centre, yaw, dist, d = self._push_line()
        grid = np.linspace(0.0, 1.0, 11)
        cands = self._candidates()
        push_ok = np.zeros((len(cands), len(grid)), dtype=bool)
        line_ok = np.zeros_like(push_ok)
        comfy = [self._reach_at_goal(m, COMFORT_MARGIN_MM, yaw, d) for m in cands]
        for i, mode in enumerate(cands):
            for j, a in enumerate(grid):
                c = centre + a * dist * d
                lined = self._push_tips(mode, c, yaw, d, self.gap + 1.0)
                line_ok[i, j] = self._reachable(self._tips_for(mode, lined)) and self._sane(mode, lined)
                push_ok[i, j] = self._reachable(
                    self._tips_for(mode, self._push_tips(mode, c, yaw, d, -self.depth - PLAN_MARGIN_MM))
                )
        plan: list[tuple[PushMode, float]] = []
        j0 = 0
        while True:
            reach = []
            for i in range(len(cands)):
                if not line_ok[i, j0] or (not plan and cands[i] == exclude):
                    reach.append(-1)
                    continue
                j = j0
                while j + 1 < len(grid) and push_ok[i, j + 1]:
                    j += 1
                reach.append(j)
            best = max(reach)
            if best <= j0:  # no mode gets further: push with the best-placed finger and hope
                fb = self._fallback_mode()
                if plan and plan[-1][0] == fb:
                    plan[-1] = (fb, 1.0)
                else:
                    plan.append((fb, 1.0))
                return plan
            top = [i for i, r in enumerate(reach) if r >= best - (1 if best < len(grid) - 1 else 0)]
            top = [i for i in top if reach[i] == len(grid) - 1] or top
            if reach[top[0]] == len(grid) - 1:
                top = [i for i in top if comfy[i]] or top
            i = top[int(rng.integers(len(top)))]
            j_end = min(reach[i], best)
            if j_end >= len(grid) - 1:
                if plan and plan[-1][0] == cands[i]:
                    plan[-1] = (cands[i], 1.0)
                else:
                    plan.append((cands[i], 1.0))
                return plan
            j_end = max(j0 + 1, j_end - 1)  # hand over a step before the reach runs out
            if plan and plan[-1][0] == cands[i]:  # the same mode again: one longer segment
                plan[-1] = (cands[i], float(grid[j_end]))
            else:
                plan.append((cands[i], float(grid[j_end])))
            j0 = j_end

    def _reach_at_goal(self, mode: PushMode, spare_mm: float, yaw: float, d: F64) -> bool:
        """Whether `mode` reaches `spare_mm` further than the push's depth with the block at the goal,
        at `yaw`, pushed along the unit vector `d`."""
        return self._reachable(self._tips_for(mode, self._push_tips(mode, self.goal, yaw, d, -self.depth - spare_mm)))

    def spare_reach_mm(self, mode: PushMode, step_mm: float = 0.5, most_mm: float = 15.0) -> float:
        """How much further than the push's depth `mode` reaches with the block at the goal (its yaw
        and push line as now), to `step_mm` (-step_mm: not even the depth)."""
        _, yaw, _, d = self._push_line()
        spare = -step_mm
        for m in np.arange(0.0, most_mm + 1e-9, step_mm):
            if not self._reach_at_goal(mode, float(m), yaw, d):
                break
            spare = float(m)
        return spare

    def _fallback_mode(self) -> PushMode:
        back = -self._push_line()[3]
        home = self.kin.home()[:, :2]
        f = int(np.argmax(home @ back))
        return PushMode((f,), (0.0,))

    # ---- the controller ------------------------------------------------------------------------
    @property
    def mode(self) -> PushMode:
        return self.plan[min(self.segment, len(self.plan) - 1)][0]

    @property
    def mode_name(self) -> str:
        """The plan's modes joined by '>', e.g. 'single-2>pair-1-3' (a hand-over)."""
        return ">".join(m.name for m, _ in self.plan)

    def _aim_from(self, centre: F64) -> None:
        """The push's origin, length and direction from the block's centre (start, replan, retry)."""
        self.start = centre
        self.dist0 = float(np.linalg.norm(self.goal - centre))
        self.d0: F64 = (self.goal - centre) / max(self.dist0, 1e-9)

    def _progress(self, centre: F64) -> float:
        return float((centre - self.start) @ self.d0) / max(self.dist0, 1e-9)

    @property
    def stop_now(self) -> float:
        """Where the current push ends (block centre to goal, mm): early on an early-stop episode's
        first push, else the episode's stop distance."""
        return self.early_stop if self.early_stop is not None and self.retries == 0 else self.stop

    def _push_speed_at(self, dist: float) -> float:
        """The push's speed with the block `dist` mm from the goal: slowing linearly to the final speed
        over the last `slow_within_mm` before the stop distance."""
        c = self.c
        if c.slow_within_mm <= 0.0:
            return self.push_speed
        f = min(1.0, max(0.0, (dist - self.stop_now) / c.slow_within_mm))
        final = min(c.final_speed_mm_s, self.push_speed)
        return final + (self.push_speed - final) * f

    def _desired(self, t: float, dt: float) -> tuple[F64, float]:
        """(target fingertips (4, 3), speed mm/s) of the current phase; advances the phase (its stall
        and timing checks use `_stalled_s` and `t`, not `dt`)."""
        centre, yaw = self._block()
        to_goal = self.goal - centre
        dist = float(np.linalg.norm(to_goal))
        d = to_goal / max(dist, 1e-9)
        if dist > 3.0:  # within a few mm of the goal the line's direction is noise: keep the last good one
            self._d_push = d
        dp = self._d_push
        mode, hand_over = self.plan[self.segment]
        idx = list(mode.fingers)
        if self.phase == "wait":
            if t < self.delay:
                return self._cmd.copy(), 0.0
            self.phase = "approach"
        if self.phase == "approach":
            target = self._push_tips(mode, centre, yaw, dp, self.gap)
            err = float(np.max(np.linalg.norm(self._cmd[idx] - target, axis=-1)))
            tips = self._tips_for(mode, target)
            for k, f in enumerate(idx):  # a straight line could cut through the block: go round it
                tips[f, :2] = self._around(self._cmd[f, :2], target[k, :2], centre, yaw)
            if err <= self.c.align_tol_mm or self._stalled_s > 2.0 * STALL_S:
                self.phase, self._t_phase = "push", t
                self._stalled_s = 0.0
            return tips, self.approach_speed
        if self.phase == "push":
            ahead = float(to_goal @ dp)
            if dist <= self.stop_now or ahead <= 0.0:
                self.phase, self._retreat_from = "retreat", self._cmd[idx].copy()
            elif hand_over < 1.0 and self._progress(centre) >= hand_over:
                self.phase = "handover"
            elif self._stalled_s > STALL_S:  # out of reach before the goal: hand over to a new plan
                self.phase, self._replan = "handover", True
                self._stalled_s = 0.0
            else:
                wob = self.wobble * math.sin(2.0 * math.pi * self.wobble_hz * (t - self._t_phase) + self.wobble_phase)
                target = self._push_tips(mode, centre, yaw, dp, -self.depth, wob * min(1.0, dist / 6.0))
                # Sliding the tips sideways while they press drags the block the wrong way (rubber on
                # the face): when the block has drifted off the line, back off and line up again.
                n = np.array([-dp[1], dp[0]])
                off = float(np.max(np.abs((self._cmd[idx, :2] - target[:, :2]) @ n)))
                if off <= self.c.realign_mm:
                    return self._tips_for(mode, target), self._push_speed_at(dist)
                self.realigns += 1
                self._seg_realigns += 1
                if self._seg_realigns > MAX_REALIGNS:  # this configuration cannot hold the line: replan
                    self.phase, self._replan = "handover", True
                    return self._cmd.copy(), self.approach_speed
                self.phase = "approach"
                return self._tips_for(mode, self._push_tips(mode, centre, yaw, dp, self.gap)), self.approach_speed
        if self.phase == "handover":
            # Back off along the line first (clear of the next pushers), then the next segment lines up.
            tips = self._cmd.copy()
            back = self._push_tips(mode, centre, yaw, dp, self.gap + 9.0)
            tips[idx] = back
            backed = float(np.max(np.linalg.norm(self._cmd[idx] - back, axis=-1))) < 1.0
            if backed or self._stalled_s > STALL_S:
                self._stalled_s = 0.0
                if self._replan or self.segment + 1 >= len(self.plan):
                    self._replan = False
                    self.replans += 1
                    self._aim_from(centre)
                    self.plan = self.plan[: self.segment + 1] + self._plan(self._rng, exclude=mode)
                self.segment += 1
                self._seg_realigns = 0
                self.phase = "approach"
                nxt = list(self.plan[self.segment][0].fingers)
                keep = [f for f in idx if f not in nxt]
                self.park[keep] = self._cmd[keep]  # stay backed off until the push ends
            return tips, self.approach_speed
        if self.phase == "retreat":
            tips = self._cmd.copy()
            tips[idx, :2] = self._retreat_from[:, :2] - self.c.retreat_mm * dp
            tips[idx, 2] = self.c.retreat_z_mm
            if float(np.max(np.linalg.norm(self._cmd[idx] - tips[idx], axis=-1))) < 0.2 or self._stalled_s > STALL_S:
                self.phase = "home" if self.c.home_after else "hold"
                self._stalled_s = 0.0
            return tips, self.approach_speed
        if self.phase == "home":
            # Back to the rest pose, where the episode began: "done" then looks nothing like a push in
            # progress, so a policy tells the two apart by the hand's pose, not by a few mm of block.
            if float(np.max(np.linalg.norm(self._cmd - self._rest_tips, axis=-1))) < 0.2 or self._stalled_s > STALL_S:
                self._stalled_s = 0.0
                if dist > self.c.retry_mm and self.retries < self.c.max_retries:
                    self._retry(centre)
                else:
                    self.phase = "hold"
            return self._rest_tips.copy(), self.approach_speed
        return self._cmd.copy(), 0.0

    def _retry(self, centre: F64) -> None:
        """A new plan from the block's state at rest, pushed with the episode's stop distance."""
        self.retries += 1
        self._aim_from(centre)
        self.park = self._park_tips()
        self.plan = self._plan(self._rng)
        self.segment, self._seg_realigns = 0, 0
        self.phase = "approach"


__all__ = [
    "COMFORT_MARGIN_MM",
    "BlockSlideExpert",
    "BlockSlideExpertConfig",
    "PushMode",
]
