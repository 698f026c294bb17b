"""A simulated DeltaHand world in MuJoCo (the optional `world` extra: pip install tilde-sdk[world]).

The fingertips follow the FK of the (virtual or real) DeltaHand's measured joints through a
compliant, force-limited coupling; an in-hand camera renders 240x320 RGB; tasks add objects,
randomised resets and success checks. See world.py for a start.
"""

from __future__ import annotations

import os
import sys
import warnings

# Headless rendering by default. mujoco picks its GL backend when first imported, so this only
# helps if nothing imported it before us; say so rather than hang in GLFW without a display.
if "MUJOCO_GL" not in os.environ:
    if "mujoco" in sys.modules and not os.environ.get("DISPLAY"):
        warnings.warn(
            "mujoco was imported before tilde_sdk.sim.world with MUJOCO_GL unset, so it chose GLFW, which needs "
            "a display: set MUJOCO_GL=egl (or osmesa) before importing mujoco to render headless",
            RuntimeWarning,
            stacklevel=2,
        )
    os.environ["MUJOCO_GL"] = "egl"

from .camera import InHandCamera, Intrinsics, hand_camera, render_callable
from .coupling import FingertipCoupling
from .model import CouplingConfig, TipConfig, WorldConfig, build_mjcf
from .shape_insert import FlowerSpec, ShapeInsert
from .tasks import TASKS, BlockSlide, CapTwist, ObjectSpec, Task
from .world import JointSource, World

TASKS[ShapeInsert.name] = ShapeInsert  # its own module (it builds on tasks.py)

__all__ = [
    "TASKS",
    "BlockSlide",
    "CapTwist",
    "CouplingConfig",
    "FingertipCoupling",
    "FlowerSpec",
    "InHandCamera",
    "Intrinsics",
    "JointSource",
    "ObjectSpec",
    "ShapeInsert",
    "Task",
    "TipConfig",
    "World",
    "WorldConfig",
    "build_mjcf",
    "hand_camera",
    "render_callable",
]
