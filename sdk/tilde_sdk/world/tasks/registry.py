"""The world's tasks by name, with what recording, running and scoring each one needs (the evaluation
suite's registry; it needs nothing of the policy): how to build the task (with the training object or
a held-out one), its expert's settings (the multimodal expert and the rest pose episodes start from),
the held-out objects, episode lengths, the info() figure its tables report, and the task the
demonstrations are recorded in.

    spec = task_spec("cap_twist")
    world = World(spec.task(spec.test_objects[0]))
    expert = spec.expert()(world, rng, spec.rest())
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..tip_control import ExpertConfig, ExpertFactory, TipPathExpert
from .base import ObjectSpec, Task
from .block_slide import DEMO_NEAR_START_P, BlockSlide, BlockSlideExpertConfig
from .cap_twist import CapTwist, CapTwistExpertConfig
from .shape_insert import FlowerSpec, ShapeInsert, ShapeInsertExpertConfig

F64 = npt.NDArray[np.float64]


@dataclass(frozen=True)
class TaskSpec:
    name: str
    task: Callable[[ObjectSpec | None], Task]  # None: the training object
    expert_config: ExpertConfig[TipPathExpert]  # the multimodal expert's settings
    test_objects: tuple[ObjectSpec, ...]
    episode_time_s: float  # demonstrations (the expert is done well inside it)
    eval_time_s: float
    error_key: str  # the task's info() figure the tables report (absolute value, mean over episodes)
    error_label: str  # its column heading
    demo_task: Callable[[], Task] | None = None  # the task the demonstrations are recorded in (None: task(None))

    def expert(self) -> ExpertFactory:
        """(world, rng, start joints) -> the expert of one episode."""
        return self.expert_config.make

    def rest(self) -> F64:
        """The rest pose (12 joint travels, mm) the episodes start from: the expert's."""
        return self.expert_config.rest_joints()

    def demonstration_task(self) -> Task:
        return self.demo_task() if self.demo_task is not None else self.task(None)

    def error(self, info: dict[str, float]) -> float:
        return abs(float(info[self.error_key]))


def _shape_insert(obj: ObjectSpec | None) -> ShapeInsert:
    if obj is not None and not isinstance(obj, FlowerSpec):
        raise TypeError(f"shape_insert takes a FlowerSpec, got {type(obj).__name__}")
    return ShapeInsert(obj)


def _cap_twist_spec(name: str, expert: CapTwistExpertConfig) -> TaskSpec:
    return TaskSpec(
        name,
        CapTwist,
        expert,
        CapTwist.TEST_OBJECTS,
        episode_time_s=6.0,
        eval_time_s=7.0,
        error_key="error_deg",
        error_label="mean angle error (deg)",
    )


def _shape_insert_spec(name: str, expert: ShapeInsertExpertConfig) -> TaskSpec:
    return TaskSpec(
        name,
        _shape_insert,
        expert,
        ShapeInsert.TEST_OBJECTS,
        episode_time_s=9.0,
        eval_time_s=10.0,
        error_key="xy_error_mm",
        error_label="mean distance to the hole (mm)",
    )


TASK_SPECS: dict[str, TaskSpec] = {
    "block_slide": TaskSpec(
        "block_slide",
        BlockSlide,
        BlockSlideExpertConfig(modes="any"),
        BlockSlide.TEST_OBJECTS,
        episode_time_s=6.0,
        eval_time_s=6.0,
        error_key="distance_mm",
        error_label="mean distance to goal (mm)",
        # As the main job records them: a share start with the block a few mm short (docs/world.md).
        demo_task=lambda: BlockSlide(near_start_p=DEMO_NEAR_START_P),
    ),
    "cap_twist": _cap_twist_spec("cap_twist", CapTwistExpertConfig()),
    # Issue 23's study: the expert in one grip (all four fingers; the multimodal expert draws among
    # three). DP with the camera, 96x128 (80x96 crop): 5/20 and 7/20 on two seeds, against 13/20 and
    # 4/20 from the three grips (docs/results.md): the grip's modes are not what holds Cap Twist back.
    "cap_twist_one_grip": _cap_twist_spec("cap_twist_one_grip", CapTwistExpertConfig(modes=("quad",))),
    "shape_insert": _shape_insert_spec("shape_insert", ShapeInsertExpertConfig()),
    # Shape Insert from an expert in one mode (always the short way round, turning while carrying, placed
    # by fingers 1 and 3: the multimodal expert's 12 modes -> 1), the same task and evaluation. At 96x128
    # (64x96 crop) DP with the camera seated 11, 18 and 14 of 20 on three seeds, against 6/20 and 13/20
    # from the 12-mode demonstrations (docs/results.md, issue 23).
    "shape_insert_one_mode": _shape_insert_spec(
        "shape_insert_one_mode",
        ShapeInsertExpertConfig(long_way_p=0.0, turn_modes=("turn-carrying",), placers=((1, 3),)),
    ),
}


def task_spec(name: str) -> TaskSpec:
    try:
        return TASK_SPECS[name]
    except KeyError:
        raise ValueError(f"unknown task {name!r}; the suite has {', '.join(TASK_SPECS)}") from None


__all__ = ["TASK_SPECS", "TaskSpec", "task_spec"]
