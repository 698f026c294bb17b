"""The small helpers every part of the world's MJCF shares: units, attribute text and the quaternions
of upright bodies (the model, each task's objects).

MuJoCo works in metres (`MM` per mm) and writes a free joint's pose as qpos (x, y, z, w, qx, qy, qz).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

F64 = npt.NDArray[np.float64]
MM = 1e-3  # metres per mm


def values(v: object) -> str:
    """Numbers as an MJCF attribute's text: space-separated, 6 significant digits."""
    return " ".join(f"{float(x):.6g}" for x in np.ravel(np.asarray(v, dtype=np.float64)))


def yaw_quat(yaw: float) -> F64:
    """The quaternion (w, x, y, z) of a turn by `yaw` rad about the vertical axis."""
    return np.array([math.cos(yaw / 2.0), 0.0, 0.0, math.sin(yaw / 2.0)])


def free_pose(qpos: npt.ArrayLike) -> tuple[F64, float, float]:
    """(centre (3,) mm, yaw rad, tilt rad) of a free joint's 7 qpos values: yaw about the vertical,
    tilt the angle between the body's z axis and the world's."""
    q = np.asarray(qpos, dtype=np.float64)
    pos: F64 = q[:3] / MM
    w, x, y, z = (float(v) for v in q[3:7])
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    up_z = 1.0 - 2.0 * (x * x + y * y)  # the body z axis's world z component
    return pos, yaw, math.acos(max(-1.0, min(1.0, up_z)))


__all__ = ["MM", "free_pose", "values", "yaw_quat"]
