"""A stand-in in-hand camera for the virtual rig: a view up from the hand centre, drawn from
the DeltaHand's measured joints through FK (no physics; the MuJoCo world replaces it).

Each fingertip is a disc at its (x, y), larger the closer it comes to the palm, so the
picture carries the hand's state the way the real camera's view of the fingers does.
"""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

from ..camera import SyntheticCamera
from ..clients.deltahand import DeltaHand
from ..hand.kinematics import HandKinematics
from ..protocol import messages as m

FINGER_COLOURS = ((230, 60, 60), (60, 200, 60), (60, 90, 230), (230, 200, 40))  # RGB


def render_fingertips(
    tips_mm: npt.NDArray[np.float64], size: tuple[int, int] = (240, 320), mm_per_px: float = 0.4
) -> npt.NDArray[np.uint8]:
    """An RGB image (h, w, 3) of four fingertips (4, 3) in hand mm, seen from the palm."""
    h, w = size
    img = np.full((h, w, 3), 40, dtype=np.uint8)
    cv2.circle(img, (w // 2, h // 2), 3, (200, 200, 200), -1)
    for f, (x, y, z) in enumerate(tips_mm):
        u = round(float(w / 2 + x / mm_per_px))
        v = round(float(h / 2 - y / mm_per_px))
        r = int(max(3.0, 0.6 * (z + 70.0)))  # z is about -61 (reaching out) to -31 mm (near the palm)
        cv2.circle(img, (u, v), r, FINGER_COLOURS[f], -1)
    return img


def hand_camera(
    hand: DeltaHand, *, fps: float = 30.0, size: tuple[int, int] = (240, 320), name: str = "in_hand"
) -> SyntheticCamera:
    """A camera that draws `hand`'s latest measured fingertips at `fps`."""
    kin: HandKinematics = hand.kinematics

    def render(_t: float) -> npt.NDArray[np.uint8]:
        st = hand.latest(m.JointState)
        joints = np.asarray(st.position_um if st is not None else (0,) * 12, dtype=np.float64) / 1000.0
        return render_fingertips(kin.fk(joints), size)

    return SyntheticCamera(render, name=name, fps=fps)
