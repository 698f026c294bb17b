"""What the evaluation suite needs to know about each world task: how to build it (with a held-out
object), its expert, the rest pose episodes start from, episode lengths, and the figure its table
reports (the error `success()` judges)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from tilde_policy.config.configuration_pipeline import DemoConfig
from tilde_policy.evaluation.direct import ExpertFactory
from tilde_sdk.sim.world import BlockSlide, CapTwist, ObjectSpec, Task, World
from tilde_sdk.sim.world.cap_expert import CapTwistExpert, CapTwistExpertConfig, cap_rest_joints
from tilde_sdk.sim.world.experts import BlockSlideExpert, BlockSlideExpertConfig, rest_joints
from tilde_sdk.sim.world.shape_insert import FlowerSpec, ShapeInsert, ShapeInsertExpert, ShapeInsertExpertConfig

F64 = npt.NDArray[np.float64]


@dataclass(frozen=True)
class TaskSpec:
    name: str
    task: Callable[[ObjectSpec | None], Task]  # None: the training object
    expert: Callable[[], ExpertFactory]  # the multimodal expert
    rest: Callable[[], F64]
    test_objects: tuple[ObjectSpec, ...]
    episode_time_s: float  # demonstrations (the expert is done well inside it)
    eval_time_s: float
    error_key: str  # the task's info() figure the tables report (absolute value, mean over episodes)
    error_label: str  # its column heading
    demo_task: Callable[[], Task] | None = None  # the task the demonstrations are recorded in (None: task(None))

    def demonstration_task(self) -> Task:
        return self.demo_task() if self.demo_task is not None else self.task(None)

    def error(self, info: dict[str, float]) -> float:
        return abs(float(info[self.error_key]))


def _block_slide_expert() -> ExpertFactory:
    def make(world: World, rng: np.random.Generator, start: F64) -> BlockSlideExpert:
        return BlockSlideExpert(world, rng, BlockSlideExpertConfig(modes="any"), start)

    return make


def _cap_twist_expert() -> ExpertFactory:
    def make(world: World, rng: np.random.Generator, start: F64) -> CapTwistExpert:
        return CapTwistExpert(world, rng, CapTwistExpertConfig(), start)

    return make


def _shape_insert_expert() -> ExpertFactory:
    def make(world: World, rng: np.random.Generator, start: F64) -> ShapeInsertExpert:
        return ShapeInsertExpert(world, rng, ShapeInsertExpertConfig(), start)

    return make


def _shape_insert(obj: ObjectSpec | None) -> ShapeInsert:
    if obj is not None and not isinstance(obj, FlowerSpec):
        raise TypeError(f"shape_insert takes a FlowerSpec, got {type(obj).__name__}")
    return ShapeInsert(obj)


TASK_SPECS: dict[str, TaskSpec] = {
    "block_slide": TaskSpec(
        "block_slide",
        lambda obj: BlockSlide(obj),
        _block_slide_expert,
        rest_joints,
        BlockSlide.TEST_OBJECTS,
        episode_time_s=6.0,
        eval_time_s=6.0,
        error_key="distance_mm",
        error_label="mean distance to goal (mm)",
        # As the main job records them: a share start with the block a few mm short (docs/world.md).
        demo_task=lambda: BlockSlide(near_start_p=DemoConfig().near_start_p),
    ),
    "cap_twist": TaskSpec(
        "cap_twist",
        lambda obj: CapTwist(obj),
        _cap_twist_expert,
        cap_rest_joints,
        CapTwist.TEST_OBJECTS,
        episode_time_s=6.0,
        eval_time_s=7.0,
        error_key="error_deg",
        error_label="mean angle error (deg)",
    ),
    "shape_insert": TaskSpec(
        "shape_insert",
        _shape_insert,
        _shape_insert_expert,
        lambda: ShapeInsertExpertConfig().rest_joints(),
        ShapeInsert.TEST_OBJECTS,
        episode_time_s=9.0,
        eval_time_s=10.0,
        error_key="xy_error_mm",
        error_label="mean distance to the hole (mm)",
    ),
}


def task_spec(name: str) -> TaskSpec:
    try:
        return TASK_SPECS[name]
    except KeyError:
        raise ValueError(f"unknown task {name!r}; the suite has {', '.join(TASK_SPECS)}") from None
