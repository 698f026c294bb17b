"""Cap Twist: turn a cap about its vertical axis by a target angle (the task; its expert: expert.py)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import numpy.typing as npt

from ...mjcf import MM, values, yaw_quat
from ..base import ObjectSpec, Task

F64 = npt.NDArray[np.float64]
# The cap's friction (sliding, torsional, rolling): grippier than a block's (base.BLOCK_FRICTION).
CAP_FRICTION = 'friction="0.8 0.005 0.0001"'


class CapTwist(Task):
    """Twist a cap about its (vertical) axis by a target angle.

    The cap is a cylinder on a fixed hinge at the table (a jar lid on its threads: damping and dry
    friction resist it). Reset: the cap's centre within `offset_mm` of the hand centre, its marker
    at a random angle; the target is `target_deg` (magnitude uniform in the range) in the `direction`
    (+1 counter-clockwise seen from above, i.e. unscrewing; 0 draws the sign at random).
    Success: the cap has turned by the target within `tolerance_deg`. A green tick on the table
    beside the cap marks the target: the angle the cap's stripe must point at, so the goal is in the
    scene (the camera sees it; the joint state alone does not).
    """

    name = "cap_twist"
    TRAIN_OBJECTS = (ObjectSpec("cap30", "cylinder", (30.0, 30.0, 14.0), 15.0, rgba=(0.85, 0.85, 0.9, 1.0)),)
    TEST_OBJECTS = (
        ObjectSpec("cap24", "cylinder", (24.0, 24.0, 14.0), 10.0, rgba=(0.8, 0.3, 0.3, 1.0)),
        ObjectSpec("cap38", "cylinder", (38.0, 38.0, 12.0), 22.0, rgba=(0.3, 0.6, 0.3, 1.0)),
        ObjectSpec("hexcap32", "prism", (32.0, 32.0, 14.0), 15.0, sides=6, rgba=(0.4, 0.4, 0.8, 1.0)),
    )

    def __init__(
        self,
        obj: ObjectSpec | None = None,
        *,
        offset_mm: float = 3.0,
        target_deg: tuple[float, float] = (30.0, 60.0),
        direction: int = 1,
        tolerance_deg: float = 10.0,
        damping_nms: float = 2e-4,
        friction_nm: float = 2e-3,
    ) -> None:
        super().__init__(obj)
        if direction not in (-1, 0, 1):
            raise ValueError(f"direction must be -1, 0 or 1, got {direction}")
        self.offset_mm = offset_mm
        self.target_range_deg = target_deg
        self.direction = direction
        self.tolerance_deg = tolerance_deg
        self.damping_nms = damping_nms
        self.friction_nm = friction_nm
        self.target_rad = 0.0
        self.start_rad = 0.0
        self.centre_mm: F64 = np.zeros(2)

    def assets_xml(self) -> str:
        return self.obj.asset_xml("cap")

    def bodies_xml(self) -> str:
        h = self.obj.height_mm * MM
        r = self.obj.radius_mm * MM
        # A radial stripe on the cap's top: the in-hand camera's view of the cap's angle.
        stripe = (
            f'<geom name="cap_marker" type="box" size="{values((0.4 * r, 0.0015, 0.0003))}" '
            f'pos="{values((0.5 * r, 0.0, 0.5 * h + 0.0003))}" contype="0" conaffinity="0" mass="0" '
            f'rgba="0.1 0.1 0.1 1"/>'
        )
        # The target: a radial tick on the table from 2 to 12 mm outside the wall, 3 mm wide (2 px of the
        # policy's 48x64 image), seen but never touched.
        tick = (
            f'<body name="cap_target" mocap="true" pos="0 0 0.0002"><geom name="cap_target" type="box" '
            f'size="{values((5.0 * MM, 1.5 * MM, 0.0002))}" pos="{values((r + 7.0 * MM, 0.0, 0.0))}" '
            f'contype="0" conaffinity="0" rgba="0.1 0.7 0.2 0.9"/></body>'
        )
        return (
            f'<body name="cap" pos="0 0 {values(0.5 * h + 0.0005)}">'
            f'<joint name="cap" type="hinge" axis="0 0 1" damping="{values(self.damping_nms)}" '
            f'frictionloss="{values(self.friction_nm)}" armature="1e-6"/>'
            f"{self.obj.geom_xml('cap', 'cap', extra=CAP_FRICTION)}"
            f"{stripe}</body>{tick}"
        )

    def bind(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        super().bind(model, data)
        self._qpos, self._dof = self._joint_adr("cap")
        self._body = self._id(mujoco.mjtObj.mjOBJ_BODY, "cap")
        self._mocap = self._mocap_id("cap_target")

    def reset(self, rng: np.random.Generator) -> None:
        r = self.offset_mm * math.sqrt(rng.uniform())
        a = rng.uniform(0.0, 2.0 * math.pi)
        self.centre_mm = np.array([r * math.cos(a), r * math.sin(a)])
        # The hinge is fixed to the world, so the cap's position is a model figure; changing it
        # between resets is allowed (mj_forward picks it up).
        self.model.body_pos[self._body][:2] = self.centre_mm * MM
        self.start_rad = rng.uniform(-math.pi, math.pi)
        sign = self.direction if self.direction != 0 else (1 if rng.uniform() < 0.5 else -1)
        self.target_rad = sign * math.radians(rng.uniform(*self.target_range_deg))
        self.data.qpos[self._qpos] = self.start_rad
        self.data.qvel[self._dof] = 0.0
        # The tick about the cap's centre at the target angle (the stripe lies along the cap's +x).
        self.data.mocap_pos[self._mocap] = (*(self.centre_mm * MM), 0.0002)
        self.data.mocap_quat[self._mocap] = yaw_quat(self.start_rad + self.target_rad)

    def turned_rad(self) -> float:
        """Rotation since reset (unwrapped: several turns count)."""
        return float(self.data.qpos[self._qpos]) - self.start_rad

    def info(self) -> dict[str, float]:
        turned = self.turned_rad()
        return {
            "turned_deg": math.degrees(turned),
            "target_deg": math.degrees(self.target_rad),
            "error_deg": math.degrees(turned - self.target_rad),
        }

    def success(self) -> bool:
        return abs(self.info()["error_deg"]) <= self.tolerance_deg

    def set_angle(self, turned_rad: float) -> None:
        """Turn the cap to `turned_rad` from its reset angle (tests, demos)."""
        self.data.qpos[self._qpos] = self.start_rad + turned_rad
        self.data.qvel[self._dof] = 0.0


__all__ = ["CapTwist"]
