"""Block Slide: slide a block across the table into a goal disc (the task; its expert: expert.py)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import numpy.typing as npt

from ...mjcf import MM, free_pose, values, yaw_quat
from ..base import BLOCK_FRICTION, ObjectSpec, Task

F64 = npt.NDArray[np.float64]
# The share of demonstrations that start with the block 4.5-8 mm short of the goal, the hand at rest
# (BlockSlide.near_start_p): where a policy that stopped short ends up (docs/world.md). Block Slide's
# demonstrations are recorded with it: the registry's demonstration task and the main job's
# (tilde_policy's DemoConfig.near_start_p); evaluation resets have none.
DEMO_NEAR_START_P = 0.2


class BlockSlide(Task):
    """Slide a block across the table into a goal disc (translation in XY; yaw is free).

    Two layouts. The default has a fixed goal region, `goal_xy_mm` (as in Push-T: the goal is part of
    the scene, so a policy needs to see where the block is, not where the goal is): the block starts
    anywhere in the box `start_x_mm` x `start_y_mm`, its yaw within `yaw_range_deg` of a face toward
    the goal. With `goal_xy_mm=None` the goal is drawn per reset instead (goal-conditioned): the block
    rests near the hand centre (within `start_radius_mm`, yaw `yaw_range_deg` about faces-toward-the-
    fingers), the goal `goal_distance_mm` away in a uniformly random direction, at most
    `goal_max_radius_mm` from the centre.
    With `near_start_p` (fixed goal only) a reset instead puts the block, that often, `near_start_mm`
    short of the goal on its line from the drawn start: demonstrations that begin where a policy that
    stopped short ends, the hand at rest and the block a few mm out (the expert pushes again from there).
    Success: the block's centre within `tolerance_mm` of the goal in XY, still upright (tilt within
    `tilt_tolerance_deg`) and on the table (not lifted more than `lift_tolerance_mm`).
    """

    name = "block_slide"
    TRAIN_OBJECTS = (ObjectSpec("cube30", "box", (30.0, 30.0, 20.0), 20.0),)
    TEST_OBJECTS = (
        ObjectSpec("cube24", "box", (24.0, 24.0, 20.0), 14.0),
        ObjectSpec("bar36x22", "box", (36.0, 22.0, 18.0), 18.0),
        ObjectSpec("puck30", "cylinder", (30.0, 30.0, 16.0), 14.0, rgba=(0.2, 0.55, 0.8, 1.0)),
        ObjectSpec("hex32", "prism", (32.0, 32.0, 20.0), 18.0, sides=6, rgba=(0.6, 0.3, 0.7, 1.0)),
    )

    def __init__(
        self,
        obj: ObjectSpec | None = None,
        *,
        # The push runs along +x, the camera's wide axis, so the block stays in view start to goal.
        goal_xy_mm: tuple[float, float] | None = (10.0, 0.0),
        start_x_mm: tuple[float, float] = (-8.0, -3.0),
        start_y_mm: tuple[float, float] = (-5.0, 5.0),
        start_radius_mm: float = 4.0,
        yaw_range_deg: float = 20.0,
        goal_distance_mm: tuple[float, float] = (12.0, 20.0),
        goal_max_radius_mm: float = 20.0,
        tolerance_mm: float = 4.0,
        tilt_tolerance_deg: float = 15.0,
        lift_tolerance_mm: float = 3.0,
        near_start_p: float = 0.0,
        near_start_mm: tuple[float, float] = (4.5, 8.0),
    ) -> None:
        super().__init__(obj)
        if not 0.0 <= near_start_p <= 1.0:
            raise ValueError(f"near_start_p must be in [0, 1], got {near_start_p}")
        if not 0.0 < near_start_mm[0] <= near_start_mm[1]:
            raise ValueError(f"near_start_mm must be 0 < low <= high, got {near_start_mm}")
        self.near_start_p, self.near_start_mm = near_start_p, near_start_mm
        self.goal_xy_mm = goal_xy_mm
        self.start_x_mm, self.start_y_mm = start_x_mm, start_y_mm
        self.start_radius_mm = start_radius_mm
        self.yaw_range_deg = yaw_range_deg
        self.goal_distance_mm = goal_distance_mm
        self.goal_max_radius_mm = goal_max_radius_mm
        self.tolerance_mm = tolerance_mm
        self.tilt_tolerance_deg = tilt_tolerance_deg
        self.lift_tolerance_mm = lift_tolerance_mm
        self.goal_mm: F64 = np.zeros(2)
        self.start_mm: F64 = np.zeros(2)
        self.near_start = False  # the last reset was a near start

    def assets_xml(self) -> str:
        return self.obj.asset_xml("block")

    def bodies_xml(self) -> str:
        z = 0.5 * self.obj.height_mm * MM
        return (
            f'<body name="block" pos="0 0 {values(z)}"><freejoint name="block"/>'
            f"{self.obj.geom_xml('block', 'block', extra=BLOCK_FRICTION)}"
            f"</body>"
            # The goal: a flat disc of the tolerance's radius on the table, seen but never touched.
            f'<body name="goal" mocap="true" pos="0 0 0.0002"><geom name="goal" type="cylinder" '
            f'size="{values(self.tolerance_mm * MM)} 0.0002" contype="0" conaffinity="0" '
            f'rgba="0.1 0.7 0.2 0.6"/></body>'
        )

    def bind(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        super().bind(model, data)
        self._qpos, self._dof = self._joint_adr("block")
        self._body = self._id(mujoco.mjtObj.mjOBJ_BODY, "block")
        self._mocap = self._mocap_id("goal")

    def reset(self, rng: np.random.Generator) -> None:
        if self.goal_xy_mm is not None:
            self.start_mm = np.array([rng.uniform(*self.start_x_mm), rng.uniform(*self.start_y_mm)])
            goal = np.asarray(self.goal_xy_mm, dtype=np.float64)
            to = goal - self.start_mm
            # A face toward the goal: the box's local +y along the push, give or take the yaw range.
            yaw = (
                math.atan2(to[1], to[0])
                - math.pi / 2.0
                + math.radians(rng.uniform(-self.yaw_range_deg, self.yaw_range_deg))
            )
            # Drawn only when enabled, so every seeded reset stays as it was by default.
            self.near_start = self.near_start_p > 0.0 and rng.random() < self.near_start_p
            if self.near_start:
                self.start_mm = goal - rng.uniform(*self.near_start_mm) * to / max(float(np.hypot(*to)), 1e-9)
        else:
            goal, yaw = self._random_goal(rng)
            self.near_start = False
        self.goal_mm = goal
        q = self.data.qpos
        q[self._qpos : self._qpos + 3] = (*(self.start_mm * MM), 0.5 * self.obj.height_mm * MM)
        q[self._qpos + 3 : self._qpos + 7] = yaw_quat(yaw)
        self.data.qvel[self._dof : self._dof + 6] = 0.0
        self.data.mocap_pos[self._mocap] = (*(goal * MM), 0.0002)

    def _random_goal(self, rng: np.random.Generator) -> tuple[F64, float]:
        r = self.start_radius_mm * math.sqrt(rng.uniform())
        a = rng.uniform(0.0, 2.0 * math.pi)
        self.start_mm = np.array([r * math.cos(a), r * math.sin(a)])
        yaw = math.pi / 4.0 + math.radians(rng.uniform(-self.yaw_range_deg, self.yaw_range_deg))
        for _ in range(1000):  # rejection: the goal must stay inside the reach radius
            d = rng.uniform(*self.goal_distance_mm)
            b = rng.uniform(0.0, 2.0 * math.pi)
            goal = self.start_mm + d * np.array([math.cos(b), math.sin(b)])
            if np.hypot(*goal) <= self.goal_max_radius_mm:
                return goal, yaw
        raise RuntimeError(f"{self.name}: no goal within {self.goal_max_radius_mm} mm; widen the ranges")

    def block_pose(self) -> tuple[F64, float, float]:
        """(centre (3,) mm above the table, yaw rad, tilt rad) of the block, from qpos."""
        return free_pose(self.data.qpos[self._qpos : self._qpos + 7])

    def info(self) -> dict[str, float]:
        pos, yaw, tilt = self.block_pose()
        return {
            "distance_mm": float(np.hypot(*(pos[:2] - self.goal_mm))),
            "tilt_deg": math.degrees(tilt),
            "lift_mm": float(pos[2] - 0.5 * self.obj.height_mm),
            "yaw_deg": math.degrees(yaw),
        }

    def success(self) -> bool:
        i = self.info()
        return (
            i["distance_mm"] <= self.tolerance_mm
            and i["tilt_deg"] <= self.tilt_tolerance_deg
            and abs(i["lift_mm"]) <= self.lift_tolerance_mm
        )

    def place_block(self, xy_mm: npt.ArrayLike, yaw: float = 0.0) -> None:
        """Put the block at rest at `xy_mm` (tests, demos); the world runs mj_forward after."""
        x, y = np.asarray(xy_mm, dtype=np.float64)
        q = self.data.qpos
        q[self._qpos : self._qpos + 7] = (x * MM, y * MM, 0.5 * self.obj.height_mm * MM, *yaw_quat(yaw))
        self.data.qvel[self._dof : self._dof + 6] = 0.0


__all__ = ["DEMO_NEAR_START_P", "BlockSlide"]
