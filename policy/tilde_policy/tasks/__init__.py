"""Scripted tasks on the virtual rig: scenes, cameras, experts, demonstrations and success checks."""

from tilde_policy.tasks.marker_reach import (
    FINGER,
    MARKER_COLOUR,
    TOLERANCE_MM,
    MarkerScene,
    ReachOutcome,
    drive,
    expert_goal,
    fingertip_error,
    marker_camera,
    min_jerk,
    record_demos,
    render_scene,
    reset_hand,
    rest_joints,
    success,
)

__all__ = [
    "FINGER",
    "MARKER_COLOUR",
    "TOLERANCE_MM",
    "MarkerScene",
    "ReachOutcome",
    "drive",
    "expert_goal",
    "fingertip_error",
    "marker_camera",
    "min_jerk",
    "record_demos",
    "render_scene",
    "reset_hand",
    "rest_joints",
    "success",
]
