"""H.264 MP4 writing through PyAV (libx264, yuv420p), one frame per tick."""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path
from types import TracebackType
from typing import Final

import av
import numpy as np
import numpy.typing as npt

# What the MP4s hold, as LeRobot's info.json names it: the stream's codec (libx264 writes H.264),
# pixel format and the x264 preset.
CODEC: Final = "h264"
ENCODER: Final = "libx264"  # Final keeps the literal type, which PyAV's add_stream overloads on
PIX_FMT: Final = "yuv420p"
PRESET: Final = "medium"


class Mp4Writer:
    """Frame i is shown at i / fps s. A small GOP (keyframe every `gop` frames) keeps
    random access cheap, as LeRobot's decoder seeks to each sampled timestamp."""

    def __init__(self, path: Path, fps: int, width: int, height: int, *, crf: int = 18, gop: int = 2) -> None:
        if width % 2 or height % 2:
            raise ValueError(f"yuv420p needs even frame sizes, got {width}x{height}; resize the images")
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.fps = fps
        self.width, self.height = width, height
        self.frames = 0
        self._container = av.open(str(path), mode="w")
        self._stream = self._container.add_stream(ENCODER, rate=fps)
        self._closed = False
        self._stream.width, self._stream.height = width, height
        self._stream.pix_fmt = PIX_FMT
        self._stream.time_base = Fraction(1, fps)
        self._stream.options = {"crf": str(crf), "g": str(gop), "preset": PRESET}

    def write(self, rgb: npt.NDArray[np.uint8]) -> None:
        if rgb.shape != (self.height, self.width, 3) or rgb.dtype != np.uint8:
            raise ValueError(f"expected ({self.height}, {self.width}, 3) uint8, got {rgb.shape} {rgb.dtype}")
        frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb), format="rgb24")
        frame.pts = self.frames
        frame.time_base = Fraction(1, self.fps)
        for packet in self._stream.encode(frame):
            self._container.mux(packet)
        self.frames += 1

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        for packet in self._stream.encode():
            self._container.mux(packet)
        self._container.close()

    def __enter__(self) -> Mp4Writer:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
