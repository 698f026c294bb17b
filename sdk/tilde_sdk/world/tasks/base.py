"""What every world task shares: the objects it adds to the scene, randomised resets, success checks.

A task contributes MJCF (its objects) before the model compiles, then binds to the compiled model.
`reset(rng)` draws a new initial state from `rng` alone (the same seed gives the same state), and
`success()` checks the goal within the task's stated tolerances. Each task has training objects and
held-out test objects (other sizes and shapes): `Task.objects("train" | "test")`; pass one as `obj`.
The tasks themselves, each with its scripted expert: block_slide/, cap_twist/, shape_insert/; the
registry of them: registry.py.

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

from ..mjcf import MM, values

Split = Literal["train", "test"]
Shape = Literal["box", "cylinder", "prism"]
# Object friction (sliding, torsional, rolling). MuJoCo takes the larger of two geoms' figures, so a
# block slides on the 0.4 table at 0.4 and the rubber tips (1.0) grip it at 1.0.
BLOCK_FRICTION = 'friction="0.4 0.005 0.0001"'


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
        return f'<mesh name="{prefix}_{self.name}" vertex="{values(verts)}"/>'

    def geom_xml(self, name: str, prefix: str, extra: str = "") -> str:
        sx, sy, sz = (0.5 * s * MM for s in self.size_mm)
        if self.shape == "box":
            shape = f'type="box" size="{values((sx, sy, sz))}"'
        elif self.shape == "cylinder":
            shape = f'type="cylinder" size="{values((sx, sz))}"'
        else:
            shape = f'type="mesh" mesh="{prefix}_{self.name}"'
        return f'<geom name="{name}" {shape} mass="{values(self.mass_g * 1e-3)}" rgba="{values(self.rgba)}" {extra}/>'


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

    def _joint_adr(self, name: str) -> tuple[int, int]:
        """(qpos address, dof address) of the joint `name`."""
        j = self._id(mujoco.mjtObj.mjOBJ_JOINT, name)
        return int(self.model.jnt_qposadr[j]), int(self.model.jnt_dofadr[j])

    def _mocap_id(self, name: str) -> int:
        """The mocap index of the (mocap) body `name`."""
        return int(self.model.body_mocapid[self._id(mujoco.mjtObj.mjOBJ_BODY, name)])


__all__ = ["BLOCK_FRICTION", "ObjectSpec", "Shape", "Split", "Task"]
