"""Labelled scenes rendered from the world: a reset (the task's own random draw), the fingers in a pose
from the demonstrations or at rest, the object posed by the task's labeller, one in-hand frame. About
7 ms a scene on one core at 96x128: 20 000 scenes take ~2.5 min."""

from __future__ import annotations

import mujoco
import numpy as np
import numpy.typing as npt

from tilde_policy.config.configuration_reader import ReaderConfig
from tilde_policy.reader.labels import labeller_for
from tilde_sdk.dataset import resize_frame
from tilde_sdk.world import InHandCamera, World
from tilde_sdk.world.tasks.registry import TaskSpec

F32 = npt.NDArray[np.float32]
F64 = npt.NDArray[np.float64]
U8 = npt.NDArray[np.uint8]


def render_scenes(
    spec: TaskSpec, n: int, seed: int, poses: F64, frames: tuple[int, int], cfg: ReaderConfig
) -> tuple[U8, F32]:
    """(n, h, w, 3) frames and (n, k) labels. `poses`: (m, 12) joint travels (mm) to draw fingers from."""
    if poses.ndim != 2 or poses.shape[1] != 12 or len(poses) == 0:
        raise ValueError(f"poses must be (m >= 1, 12) joint travels, got {poses.shape}")
    world = World(spec.task(None), seed=seed)
    task = world.task
    assert task is not None  # built with one
    label = labeller_for(task)
    rest = spec.rest()
    rng = np.random.default_rng(seed)
    cam = InHandCamera(world)
    images, labels = [], []
    try:
        for _ in range(n):
            world.reset(rng, joints_mm=rest)
            j = poses[rng.integers(len(poses))] if rng.uniform() < cfg.pose_p else rest
            world.joints_mm = np.array(j, dtype=np.float64)
            world.coupling.place(world.kinematics.fk(world.joints_mm))
            labels.append(label.draw(task, rng))
            mujoco.mj_forward(world.model, world.data)
            images.append(resize_frame(cam.render(), frames))
    finally:
        cam.close()
    return np.stack(images), np.stack(labels)
