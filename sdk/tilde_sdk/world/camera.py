"""The in-hand camera: at the hand centre on the palm plane, looking down (-z), 240x320 RGB.

Intrinsics (pinhole, no distortion) follow from the vertical field of view `fovy` and the image
size (h, w), with square pixels and the principal point at the image centre:

    fy = (h / 2) / tan(fovy / 2),  fx = fy,  cx = w / 2,  cy = h / 2

in continuous pixel coordinates (pixel (0, 0) covers [0, 1) x [0, 1), so its centre is (0.5, 0.5)).
A point (x, y, z) in the hand frame (mm, z < 0 below the palm) projects to

    u = cx + fx * x / (-z),   v = cy - fy * y / (-z)

so image right is hand +x and image up is hand +y (a top view). With the default fovy 60 deg:
fx = fy = 207.85 px, cx = 160, cy = 120; at the table (64 mm down) the view spans about
98 x 74 mm.

The renderer draws the scene plus the finger legs (capsules from each carriage joint to the
simulated platform), so the image carries the fingers' state as the real camera's view does.
MUJOCO_GL defaults to egl (headless); set it to osmesa before importing to use software GL.
"""

from __future__ import annotations

import math
import os
import threading
from dataclasses import dataclass

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np
import numpy.typing as npt

from ..camera import SyntheticCamera
from ..camera.synthetic import Render
from .mjcf import MM
from .world import World

F64 = npt.NDArray[np.float64]
U8 = npt.NDArray[np.uint8]
LEG_RADIUS_MM = 1.5
LEG_RGBA = np.array([0.55, 0.55, 0.6, 1.0], dtype=np.float32)


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics, px (see the module doc for the conventions)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    @classmethod
    def from_fovy(cls, fovy_deg: float, size: tuple[int, int]) -> Intrinsics:
        h, w = size
        f = 0.5 * h / math.tan(math.radians(fovy_deg) / 2.0)
        return cls(f, f, 0.5 * w, 0.5 * h, w, h)

    def matrix(self) -> F64:
        """The 3x3 K for camera axes x right, y down, z forward (OpenCV's convention)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def project_hand(self, points_mm: npt.ArrayLike) -> F64:
        """(..., 3) hand-frame points (z < 0) -> (..., 2) pixel coordinates (u, v)."""
        p = np.asarray(points_mm, dtype=np.float64)
        depth = -p[..., 2]
        out: F64 = np.stack([self.cx + self.fx * p[..., 0] / depth, self.cy - self.fy * p[..., 1] / depth], -1)
        return out


class InHandCamera:
    """Renders a World's in-hand camera. The GL context belongs to the thread that first renders,
    so create and use one per thread (hand_camera() below does)."""

    def __init__(self, world: World, size: tuple[int, int] | None = None, draw_legs: bool = True) -> None:
        self.world = world
        self.size = size if size is not None else world.config.camera_size
        self.intrinsics = Intrinsics.from_fovy(world.config.camera_fovy_deg, self.size)
        self.draw_legs = draw_legs
        self._renderer: mujoco.Renderer | None = None
        self._buf: U8 = np.zeros((*self.size, 3), dtype=np.uint8)
        kin = world.kinematics
        g = kin.geometry
        # Per joint (3f + k): the tower's horizontal position and its platform joint's offset, mm.
        towers = np.deg2rad(np.asarray(g.tower_angles_deg, dtype=np.float64))  # (4, 3)
        u = np.stack([np.cos(towers), np.sin(towers)], -1)  # (4, 3, 2)
        self._carriage_xy: F64 = (kin.centres[:, None, :2] + g.base_radius_mm * u).reshape(-1, 2)
        self._platform_off: F64 = np.concatenate([g.platform_radius_mm * u, np.zeros((4, 3, 1))], -1).reshape(-1, 3)
        self._platform_off[:, 2] = g.tip_offset_mm  # the platform sits tip_offset above the tip point

    def _legs_world_m(self) -> tuple[F64, F64]:
        """(12, 3) carriage joints and (12, 3) platform joints, world m."""
        w = self.world
        carriage = np.concatenate([self._carriage_xy, -w.joints_mm[:, None]], -1)
        platform = np.repeat(w.fingertips_mm(), 3, axis=0) + self._platform_off
        return w.hand_to_world_m(carriage), w.hand_to_world_m(platform)

    def render(self) -> U8:
        """One (h, w, 3) uint8 RGB frame of the world's current state (a new array)."""
        if self._renderer is None:
            h, w = self.size
            self._renderer = mujoco.Renderer(self.world.model, h, w)
        r = self._renderer
        with self.world.lock:
            r.update_scene(self.world.data, camera="in_hand")
            if self.draw_legs:
                self._add_legs(r.scene)
        r.render(out=self._buf)
        return self._buf.copy()

    def _add_legs(self, scene: mujoco.MjvScene) -> None:
        a, b = self._legs_world_m()
        eye3, eye9 = np.zeros(3), np.eye(3).ravel()
        for i in range(len(a)):
            if scene.ngeom >= scene.maxgeom:
                return
            g = scene.geoms[scene.ngeom]
            mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CAPSULE, eye3, eye3, eye9, LEG_RGBA)
            mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, LEG_RADIUS_MM * MM, a[i], b[i])
            scene.ngeom += 1

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def render_callable(world: World, size: tuple[int, int] | None = None) -> Render:
    """A `Render` (t -> image) for tilde_sdk.camera.SyntheticCamera: renders the world's current
    state whatever t is (the world's own clock moves it), with one renderer per calling thread."""
    local = threading.local()

    def render(_t: float) -> U8:
        cam: InHandCamera | None = getattr(local, "cam", None)
        if cam is None:
            cam = local.cam = InHandCamera(world, size)
        return cam.render()

    return render


def hand_camera(world: World, *, fps: float = 30.0, name: str = "in_hand") -> SyntheticCamera:
    """The world's in-hand camera as an SDK camera (its own thread at `fps`), like the real one."""
    return SyntheticCamera(render_callable(world), name=name, fps=fps)
