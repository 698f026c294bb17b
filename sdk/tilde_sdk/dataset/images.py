"""The one image resize of the dataset, shared by the build and by a policy runner at deployment,
so a policy sees frames prepared the way its training frames were."""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

RESIZE_INTERPOLATION = cv2.INTER_AREA  # antialiased down-scaling


def resize_frame(image: npt.NDArray[np.uint8], size: tuple[int, int] | None) -> npt.NDArray[np.uint8]:
    """(H, W, 3) uint8 RGB to `size` = (height, width); unchanged when it already is, or when size is None."""
    if size is None or tuple(image.shape[:2]) == tuple(size):
        return image
    return np.asarray(cv2.resize(image, (size[1], size[0]), interpolation=RESIZE_INTERPOLATION), np.uint8)
