"""The DeltaHand's twelve joints as LeRobot names them: `finger<f>_joint<j>`, in mm of actuator travel.

Order is the firmware's (and the SDK's): finger f owns joints 3f, 3f+1, 3f+2, so the names run
finger0_joint0, finger0_joint1, finger0_joint2, finger1_joint0, ... finger3_joint2. Joint j of a
finger is its j-th linear actuator (tower), 0 mm at the top of the stroke, 20 mm at the bottom.

The names are those of `tilde dataset export-lerobot` (tilde_sdk.dataset.lerobot.JOINT_NAMES), with
no `.pos` suffix, so a dataset recorded with `lerobot-record` and a Tilde export have the same
features and LeRobot merges them.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import numpy.typing as npt

N_FINGERS = 4
JOINTS_PER_FINGER = 3
N_JOINTS = N_FINGERS * JOINTS_PER_FINGER
JOINT_NAMES: tuple[str, ...] = tuple(f"finger{f}_joint{j}" for f in range(N_FINGERS) for j in range(JOINTS_PER_FINGER))

F64 = npt.NDArray[np.float64]


def joint_features() -> dict[str, type]:
    """{name: float} in joint order: LeRobot's feature spec for proprioception and actions."""
    return dict.fromkeys(JOINT_NAMES, float)


def to_vector(values: Mapping[str, Any], what: str = "action") -> F64:
    """The 12 joint values of a LeRobot action or observation dict, in firmware order (mm).
    Extra keys (camera images) are ignored; a missing joint is a KeyError naming it."""
    missing = [n for n in JOINT_NAMES if n not in values]
    if missing:
        extra = sorted(k for k in values if k not in JOINT_NAMES)
        raise KeyError(f"{what}: missing joints {missing}; got unexpected keys {extra}; expected {list(JOINT_NAMES)}")
    out = np.array([float(values[n]) for n in JOINT_NAMES], dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(out))
    if bad.size:
        raise ValueError(f"{what}: not finite at {[JOINT_NAMES[i] for i in bad]}")
    return out


def to_dict(values: npt.ArrayLike) -> dict[str, float]:
    """12 values in firmware order as {name: float}."""
    a = np.asarray(values, dtype=np.float64).reshape(-1)
    if a.shape != (N_JOINTS,):
        raise ValueError(f"expected {N_JOINTS} joint values, got shape {a.shape}")
    return {n: float(v) for n, v in zip(JOINT_NAMES, a, strict=True)}
