"""A simulated DeltaHand world in MuJoCo (the optional `world` extra: pip install tilde-sdk[world]).

The fingertips follow the FK of the (virtual or real) DeltaHand's measured joints through a
compliant, force-limited coupling; an in-hand camera renders 240x320 RGB; tasks add objects,
randomised resets and success checks, each with a scripted expert (tasks/; the expert base and one
episode without boards: tip_control.py). See world.py for a start. It drives no board itself: the
virtual boards are tilde_sdk.sim's.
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
            "mujoco was imported before tilde_sdk.world with MUJOCO_GL unset, so it chose GLFW, which needs "
            "a display: set MUJOCO_GL=egl (or osmesa) before importing mujoco to render headless",
            RuntimeWarning,
            stacklevel=2,
        )
    os.environ["MUJOCO_GL"] = "egl"

from .camera import InHandCamera, Intrinsics, hand_camera, render_callable
from .coupling import FingertipCoupling
from .model import CouplingConfig, TipConfig, WorldConfig, build_mjcf
from .tasks.base import ObjectSpec, Task
from .tasks.block_slide import BlockSlide
from .tasks.cap_twist import CapTwist
from .tasks.shape_insert import FlowerSpec, ShapeInsert
from .world import JointSource, World

__all__ = [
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
