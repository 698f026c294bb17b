"""The world's tasks: the objects each one adds to the scene, randomised resets, success checks.

A task contributes MJCF (its objects) before the model compiles, then binds to the compiled model.
`reset(rng)` draws a new initial state from `rng` alone (the same seed gives the same state), and
`success()` checks the goal within the task's stated tolerances. Each task has training objects and
held-out test objects (other sizes and shapes): `Task.objects("train" | "test")`; pass one as `obj`.

Positions are in the hand frame's x, y (mm), which are world x, y (model.py); heights are above
the table top.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar, Literal

import mujoco
import numpy as np
import numpy.typing as npt

from .model import MM

F64 = npt.NDArray[np.float64]
Split = Literal["train", "test"]
Shape = Literal["box", "cylinder", "prism"]
# Object friction (sliding, torsional, rolling). MuJoCo takes the larger of two geoms' figures, so a
# block slides on the 0.4 table at 0.4 and the rubber tips (1.0) grip it at 1.0.
BLOCK_FRICTION = 'friction="0.4 0.005 0.0001"'
CAP_FRICTION = 'friction="0.8 0.005 0.0001"'


@dataclass(frozen=True)
class ObjectSpec:
    """One rigid object. Sizes in mm: box (x, y, height); cylinder (diameter, -, height);
    prism: a regular `sides`-gon of circumscribed diameter size[0], height size[2]."""

    name: str
    shape: Shape
    size_mm: tuple[float, float, float]
    mass_g: float = 20.0
    sides: int = 6
    rgba: tuple[float, float, float, float] = (0.85, 0.45, 0.15, 1.0)

    @property
    def height_mm(self) -> float:
        return self.size_mm[2]

    @property
    def radius_mm(self) -> float:
        """The radius of the smallest upright cylinder about the centre holding the object."""
        if self.shape == "box":
            return 0.5 * math.hypot(self.size_mm[0], self.size_mm[1])
        return 0.5 * self.size_mm[0]

    def asset_xml(self, prefix: str) -> str:
        """A mesh asset for prisms (MuJoCo has no prism primitive), else nothing."""
        if self.shape != "prism":
            return ""
        r, h = 0.5 * self.size_mm[0] * MM, 0.5 * self.height_mm * MM
        a = np.arange(self.sides) * 2.0 * np.pi / self.sides
        verts = [(r * math.cos(t), r * math.sin(t), z) for z in (-h, h) for t in a]
        return f'<mesh name="{prefix}_{self.name}" vertex="{_v(verts)}"/>'

    def geom_xml(self, name: str, prefix: str, extra: str = "") -> str:
        sx, sy, sz = (0.5 * s * MM for s in self.size_mm)
        if self.shape == "box":
            shape = f'type="box" size="{_v((sx, sy, sz))}"'
        elif self.shape == "cylinder":
            shape = f'type="cylinder" size="{_v((sx, sz))}"'
        else:
            shape = f'type="mesh" mesh="{prefix}_{self.name}"'
        return f'<geom name="{name}" {shape} mass="{_v(self.mass_g * 1e-3)}" rgba="{_v(self.rgba)}" {extra}/>'


def _v(values: object) -> str:
    return " ".join(f"{float(v):.6g}" for v in np.ravel(np.asarray(values, dtype=np.float64)))


def _yaw_quat(yaw: float) -> F64:
    return np.array([math.cos(yaw / 2.0), 0.0, 0.0, math.sin(yaw / 2.0)])


class Task(ABC):
    """A task in the world. Subclasses set `name`, TRAIN_OBJECTS and TEST_OBJECTS."""

    name: ClassVar[str]
    TRAIN_OBJECTS: ClassVar[tuple[ObjectSpec, ...]]
    TEST_OBJECTS: ClassVar[tuple[ObjectSpec, ...]]

    def __init__(self, obj: ObjectSpec | None = None) -> None:
        self.obj = obj if obj is not None else self.TRAIN_OBJECTS[0]
        self._model: mujoco.MjModel | None = None
        self._data: mujoco.MjData | None = None

    @classmethod
    def objects(cls, split: Split = "train") -> tuple[ObjectSpec, ...]:
        return cls.TRAIN_OBJECTS if split == "train" else cls.TEST_OBJECTS

    @property
    def model(self) -> mujoco.MjModel:
        if self._model is None:
            raise RuntimeError(f"{self.name}: not bound to a world yet")
        return self._model

    @property
    def data(self) -> mujoco.MjData:
        if self._data is None:
            raise RuntimeError(f"{self.name}: not bound to a world yet")
        return self._data

    @abstractmethod
    def assets_xml(self) -> str: ...

    @abstractmethod
    def bodies_xml(self) -> str: ...

    def bind(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        self._model, self._data = model, data

    @abstractmethod
    def reset(self, rng: np.random.Generator) -> None:
        """Set a random initial state (qpos, goal) from `rng`; the world runs mj_forward after."""

    @abstractmethod
    def success(self) -> bool: ...

    @abstractmethod
    def info(self) -> dict[str, float]:
        """The figures success() judges (errors against the goal), for logs and evaluation."""

    def _id(self, kind: mujoco.mjtObj, name: str) -> int:
        i = int(mujoco.mj_name2id(self.model, kind, name))
        if i < 0:
            raise KeyError(f"{self.name}: no {kind.name} named {name!r} in the model")
        return i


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
            f'<body name="block" pos="0 0 {_v(z)}"><freejoint name="block"/>'
            f"{self.obj.geom_xml('block', 'block', extra=BLOCK_FRICTION)}"
            f"</body>"
            # The goal: a flat disc of the tolerance's radius on the table, seen but never touched.
            f'<body name="goal" mocap="true" pos="0 0 0.0002"><geom name="goal" type="cylinder" '
            f'size="{_v(self.tolerance_mm * MM)} 0.0002" contype="0" conaffinity="0" rgba="0.1 0.7 0.2 0.6"/></body>'
        )

    def bind(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        super().bind(model, data)
        j = self._id(mujoco.mjtObj.mjOBJ_JOINT, "block")
        self._qpos = int(model.jnt_qposadr[j])
        self._dof = int(model.jnt_dofadr[j])
        self._body = self._id(mujoco.mjtObj.mjOBJ_BODY, "block")
        self._mocap = int(model.body_mocapid[self._id(mujoco.mjtObj.mjOBJ_BODY, "goal")])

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
        q[self._qpos + 3 : self._qpos + 7] = _yaw_quat(yaw)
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
        q = self.data.qpos[self._qpos : self._qpos + 7]
        pos: F64 = np.asarray(q[:3], dtype=np.float64) / MM
        w, x, y, z = (float(v) for v in q[3:7])
        yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        up_z = 1.0 - 2.0 * (x * x + y * y)  # the body z axis's world z component
        return pos, yaw, math.acos(max(-1.0, min(1.0, up_z)))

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
        q[self._qpos : self._qpos + 7] = (x * MM, y * MM, 0.5 * self.obj.height_mm * MM, *_yaw_quat(yaw))
        self.data.qvel[self._dof : self._dof + 6] = 0.0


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
            f'<geom name="cap_marker" type="box" size="{_v((0.4 * r, 0.0015, 0.0003))}" '
            f'pos="{_v((0.5 * r, 0.0, 0.5 * h + 0.0003))}" contype="0" conaffinity="0" mass="0" rgba="0.1 0.1 0.1 1"/>'
        )
        # The target: a radial tick on the table from 2 to 12 mm outside the wall, 3 mm wide (2 px of the
        # policy's 48x64 image), seen but never touched.
        tick = (
            f'<body name="cap_target" mocap="true" pos="0 0 0.0002"><geom name="cap_target" type="box" '
            f'size="{_v((5.0 * MM, 1.5 * MM, 0.0002))}" pos="{_v((r + 7.0 * MM, 0.0, 0.0))}" '
            f'contype="0" conaffinity="0" rgba="0.1 0.7 0.2 0.9"/></body>'
        )
        return (
            f'<body name="cap" pos="0 0 {_v(0.5 * h + 0.0005)}">'
            f'<joint name="cap" type="hinge" axis="0 0 1" damping="{_v(self.damping_nms)}" '
            f'frictionloss="{_v(self.friction_nm)}" armature="1e-6"/>'
            f"{self.obj.geom_xml('cap', 'cap', extra=CAP_FRICTION)}"
            f"{stripe}</body>{tick}"
        )

    def bind(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        super().bind(model, data)
        j = self._id(mujoco.mjtObj.mjOBJ_JOINT, "cap")
        self._qpos = int(model.jnt_qposadr[j])
        self._dof = int(model.jnt_dofadr[j])
        self._body = self._id(mujoco.mjtObj.mjOBJ_BODY, "cap")
        self._mocap = int(model.body_mocapid[self._id(mujoco.mjtObj.mjOBJ_BODY, "cap_target")])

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
        self.data.mocap_quat[self._mocap] = _yaw_quat(self.start_rad + self.target_rad)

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


TASKS: dict[str, type[Task]] = {t.name: t for t in (BlockSlide, CapTwist)}
