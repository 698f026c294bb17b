"""What a scene reader learns to read, per task: each labeller poses the task's object at random in a
reset world and returns the answer the policy must take from the pixels (the simulator knows it; the
joint state does not). Only tasks listed in LABELLERS have one."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt

from tilde_sdk.world.tasks.base import Task
from tilde_sdk.world.tasks.cap_twist import CapTwist

F32 = npt.NDArray[np.float32]


class SceneLabel(Protocol):
    @property
    def names(self) -> tuple[str, ...]: ...  # one per label column (the reader's report)

    @property
    def scale(self) -> float: ...  # labels are regressed divided by this (about one unit of spread)

    def draw(self, task: Task, rng: np.random.Generator) -> F32: ...


@dataclass(frozen=True)
class CapTwistRemaining:
    """The turn still to go (deg): the target less what the cap has turned. The cap is drawn turned
    from a little backwards to past the target, or (`rest_p`) not at all, as at an episode's start."""

    names: tuple[str, ...] = ("remaining_deg",)
    scale: float = 30.0
    turned_deg: tuple[float, float] = (-10.0, 75.0)  # in the target's direction
    rest_p: float = 0.2

    def draw(self, task: Task, rng: np.random.Generator) -> F32:
        if not isinstance(task, CapTwist):
            raise TypeError(f"CapTwistRemaining labels a CapTwist, got {type(task).__name__}")
        sign = 1.0 if task.target_rad >= 0 else -1.0
        turned = 0.0 if rng.uniform() < self.rest_p else sign * math.radians(rng.uniform(*self.turned_deg))
        task.set_angle(turned)
        return np.array([math.degrees(task.target_rad - turned)], dtype=np.float32)


LABELLERS: dict[type[Task], SceneLabel] = {CapTwist: CapTwistRemaining()}


def labeller_for(task: Task) -> SceneLabel:
    """The labeller of `task`'s type, or a ValueError naming the tasks that have one."""
    for kind, label in LABELLERS.items():
        if isinstance(task, kind):
            return label
    known = ", ".join(k.name for k in LABELLERS)
    raise ValueError(f"no scene reader for {task.name!r}: scene labels exist for {known}")
