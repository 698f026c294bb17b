"""Shape Insert: bring a flower-shaped block into its matching hole, turning and sliding it.

Geometry (mm; hand-frame x, y; heights above the table top)
------------------------------------------------------------
* The block (`FlowerSpec`): MuJoCo collides convex geoms only, so the flower is a union of upright
  discs in one body on a free joint: a centre disc (`centre_radius_mm`) and `petals` petal discs
  (`petal_radius_mm`) centred on a ring (`ring_radius_mm`), each a 32-gon prism mesh (MuJoCo cylinders
  gave rare spurious deep contacts against the board). It looks the same after a turn by its period
  2π/N, so its yaw only matters modulo that. The centre disc covers the petals' inner sides
  (`centre_radius_mm >= sqrt(ring² - petal²)`), so the outline is star-shaped about the centre: every
  ray from the centre leaves it once (the hole and the expert's contact points rely on that).
* The hole: a board `depth_mm` (4) thick on the table with the flower cut through it: the block's
  outline grown by `clearance_mm` (0.75), chamfered at the top (`chamfer_mm` 1.0 wider over the top
  `chamfer_height_mm` 1.5), so a block within about a millimetre and ~10° slides in. Around the hole the
  board is ~60 convex wedges (mesh geoms: the region between the hole's wall and a square round it,
  between two rays from the hole's centre, is a wedge cut by half-planes, hence convex); four boxes
  make the rest. The light table shows through the hole: a light flower in the dark board for the
  in-hand camera. (A heightfield board was tried: a block on its flat part touched every cell under it,
  ~250 contacts and ~1 ms a step.) `bind` turns MuJoCo's multi-point convex collision off for this
  world's model: with it, a flat block resting on the wedges was sometimes launched.
* Layout (default; a fixed hole, as BlockSlide's fixed goal): hole centre (6, 0), its yaw such that a
  symmetry line of the flower (apex or notch direction) lies along the y axis (0° for 4 and 6 petals,
  18° for 5); the block on the board at centre x in [-23, -19], y in [-4, 4], yaw uniform, redrawn while
  its outline would overlap the hole's (plus 0.5 mm). Both are fully in the camera's view.

Success (`ShapeInsert.success`): the block has dropped into the hole: its bottom within
`sink_tolerance_mm` (0.6) of the table (sunk at least 3.4 of the 4 mm), tilt within `tilt_tolerance_deg`
(5), centre within `xy_tolerance_mm` (1.5) of the hole's and yaw within `yaw_tolerance_deg` (8) of the
hole's modulo the symmetry. Sunk and flat imply the last two (the clearance leaves ~0.8 mm and ~6°);
they are checked so no other pose can pass. `info()`: xy_error_mm, yaw_error_deg (signed, in
(-period/2, period/2]), sink_mm (0 on the board, 4 in the hole), tilt_deg.

Objects: train `flower5` (5 petals, ⌀23 x 16, 12 g); held out `flower4`, `flower6` (other petal counts;
flower6 15 tall), `flower5s` (smaller, ⌀20), `flower5l` (larger and taller, ⌀25 x 18), each its own hole.

The block's expert: expert.py (its geometry and plan: planning.py).
"""

from __future__ import annotations

import math
from typing import ClassVar

import mujoco
import numpy as np
import numpy.typing as npt

from ...mjcf import MM, free_pose, values, yaw_quat
from ..base import BLOCK_FRICTION, Task
from .flower import FlowerSpec, wrap_period

F64 = npt.NDArray[np.float64]
HOLE_SLICES = 48  # uniform angular steps of the wedges around the hole (plus the outline's corners)
BOARD_RGBA = (0.16, 0.22, 0.34, 1.0)  # dark slate: the light table shows through the hole
BOARD_FRICTION = 'friction="0.4 0.005 0.0001"'  # as the table's


def _convex_hull(points: F64, directions: int = 96) -> F64:
    """The convex hull (counter-clockwise, (M, 2)) of 2-D points: Andrew's monotone chain over the
    points extreme along `directions` evenly spread directions (the hull's corners, to within the
    points' spacing), so it runs over a few dozen points rather than thousands."""
    p = np.asarray(points, dtype=np.float64)
    if len(p) == 0:
        return p.reshape(0, 2)
    a = np.arange(directions) * 2.0 * np.pi / directions
    p = np.unique(p[np.argmax(p @ np.stack([np.cos(a), np.sin(a)]), axis=0)], axis=0)
    if len(p) < 3:
        return p

    def cross(o: F64, a: F64, b: F64) -> float:
        return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))

    def half(seq: F64) -> list[F64]:
        out: list[F64] = []
        for q in seq:
            while len(out) >= 2 and cross(out[-2], out[-1], q) <= 0.0:
                out.pop()
            out.append(q)
        return out

    lower, upper = half(p), half(p[::-1])
    return np.array(lower[:-1] + upper[:-1])


class ShapeInsert(Task):
    """Bring a flower-shaped block into its matching hole in a board (translation and rotation).

    Reset: the block on the board with its centre uniform in `start_x_mm` x `start_y_mm` and a uniform
    yaw, redrawn while its outline would overlap the hole's (plus `start_gap_mm`). The hole is fixed
    (`hole_xy_mm`, `hole_yaw_deg`): part of the scene, as BlockSlide's default goal.
    Success: sunk into the hole (bottom within `sink_tolerance_mm` of the table), flat (tilt within
    `tilt_tolerance_deg`), centre within `xy_tolerance_mm` and yaw within `yaw_tolerance_deg` (modulo
    the flower's symmetry) of the hole's. See the module doc for the geometry.
    """

    name = "shape_insert"
    TRAIN_OBJECTS: ClassVar[tuple[FlowerSpec, ...]] = (
        FlowerSpec("flower5", mass_g=12.0, rgba=(0.85, 0.35, 0.65, 1.0)),
    )
    TEST_OBJECTS: ClassVar[tuple[FlowerSpec, ...]] = (
        FlowerSpec(
            "flower4", mass_g=12.0, rgba=(0.25, 0.7, 0.8, 1.0), petals=4, ring_radius_mm=6.5, petal_radius_mm=5.0
        ),
        FlowerSpec(
            "flower6",
            mass_g=10.0,
            rgba=(0.95, 0.55, 0.2, 1.0),
            petals=6,
            ring_radius_mm=7.5,
            petal_radius_mm=4.0,
            centre_radius_mm=7.5,
            block_height_mm=15.0,
        ),
        FlowerSpec(
            "flower5s",
            mass_g=8.0,
            rgba=(0.6, 0.35, 0.85, 1.0),
            ring_radius_mm=6.0,
            petal_radius_mm=4.0,
            centre_radius_mm=6.0,
        ),
        FlowerSpec(
            "flower5l",
            mass_g=16.0,
            rgba=(0.9, 0.9, 0.92, 1.0),
            ring_radius_mm=7.5,
            petal_radius_mm=5.0,
            centre_radius_mm=7.5,
            block_height_mm=18.0,
        ),
    )

    def __init__(
        self,
        obj: FlowerSpec | None = None,
        *,
        hole_xy_mm: tuple[float, float] = (6.0, 0.0),
        hole_yaw_deg: float | None = None,
        start_x_mm: tuple[float, float] = (-23.0, -19.0),
        start_y_mm: tuple[float, float] = (-4.0, 4.0),
        start_gap_mm: float = 0.5,
        depth_mm: float = 4.0,
        clearance_mm: float = 0.75,
        chamfer_mm: float = 1.0,
        chamfer_height_mm: float = 1.5,
        board_x_mm: tuple[float, float] = (-54.0, 28.0),
        board_y_mm: tuple[float, float] = (-26.0, 26.0),
        xy_tolerance_mm: float = 1.5,
        yaw_tolerance_deg: float = 8.0,
        sink_tolerance_mm: float = 0.6,
        tilt_tolerance_deg: float = 5.0,
    ) -> None:
        flower = obj if obj is not None else self.TRAIN_OBJECTS[0]
        if not isinstance(flower, FlowerSpec):
            raise TypeError(f"ShapeInsert needs a FlowerSpec, got {type(flower).__name__}")
        super().__init__(flower)
        self.flower = flower
        self.hole_mm: F64 = np.asarray(hole_xy_mm, dtype=np.float64)
        # Default: a symmetry line of the flower (apex or notch direction) along the y axis, across which
        # fingers 0 and 3 can pinch it at the hand-over (see ShapeInsertExpert).
        half = math.pi / flower.petals
        self.hole_yaw = (math.pi / 2.0) % half if hole_yaw_deg is None else math.radians(hole_yaw_deg)
        self.start_x_mm, self.start_y_mm = start_x_mm, start_y_mm
        self.start_gap_mm = start_gap_mm
        self.depth_mm = depth_mm
        self.clearance_mm = clearance_mm
        self.chamfer_mm = chamfer_mm
        self.chamfer_height_mm = chamfer_height_mm
        self.board_x_mm, self.board_y_mm = board_x_mm, board_y_mm
        self.xy_tolerance_mm = xy_tolerance_mm
        self.yaw_tolerance_deg = yaw_tolerance_deg
        self.sink_tolerance_mm = sink_tolerance_mm
        self.tilt_tolerance_deg = tilt_tolerance_deg
        if not 0.0 < chamfer_height_mm < depth_mm or clearance_mm <= 0.0 or chamfer_mm < 0.0:
            raise ValueError("need clearance > 0, chamfer >= 0 and 0 < chamfer height < depth")
        # The square (half side) around the hole that the wedges fill; boxes make the rest of the board.
        self.square_mm = self.hole_radius_mm + 2.5
        hx, hy = self.hole_mm
        s = self.square_mm
        if not (
            board_x_mm[0] < hx - s and hx + s < board_x_mm[1] and board_y_mm[0] < hy - s and hy + s < board_y_mm[1]
        ):
            raise ValueError("the board must hold the hole's square")
        far = max(
            math.hypot(x - hx, y - hy) for x in start_x_mm for y in start_y_mm
        )  # the start box's corner furthest from the hole
        if far < self.flower.outer_radius_mm + self.hole_radius_mm + start_gap_mm:
            raise ValueError(f"{self.flower.name}: no start in the box is clear of the hole; move the box")
        self.start_mm: F64 = np.zeros(2)
        self.start_yaw = 0.0

    # ---- geometry ---------------------------------------------------------------------------
    @property
    def hole_radius_mm(self) -> float:
        """The hole's outer radius at the board's top (outline + clearance + chamfer)."""
        return self.flower.outer_radius_mm + self.clearance_mm + self.chamfer_mm

    def hole_radial_mm(self, theta: npt.ArrayLike, grow_mm: float = 0.0) -> F64:
        """The hole's wall (the block's outline + clearance + `grow_mm`) along world angles `theta`."""
        t = np.asarray(theta, dtype=np.float64) - self.hole_yaw
        return self.flower.radial_mm(t, self.clearance_mm + grow_mm)

    def _wedge_angles(self) -> F64:
        """World angles (about the hole's centre) bounding the wedges: a uniform set plus the corners of
        the wall's and of the chamfer top's outline (where the outermost disc changes) and the square's
        corners, so each wedge's inner side follows one arc and its outer side one edge of the square."""
        n_fine = 3600
        fine = np.linspace(0.0, 2.0 * np.pi, n_fine, endpoint=False)
        corners = []
        for grow in (self.clearance_mm, self.clearance_mm + self.chamfer_mm):

            def owner(a: npt.ArrayLike, grow: float = grow) -> npt.NDArray[np.intp]:
                out: npt.NDArray[np.intp] = np.argmax(self.flower.exits_mm(np.asarray(a) - self.hole_yaw, grow), -1)
                return out

            own = owner(fine)
            for i in np.flatnonzero(own != np.roll(own, -1)):  # bisect each change between fine[i], fine[i+1]
                lo, hi = float(fine[i]), float(fine[i]) + 2.0 * np.pi / n_fine
                first = int(own[i])
                for _ in range(30):
                    mid = 0.5 * (lo + hi)
                    lo, hi = (mid, hi) if int(owner(mid)) == first else (lo, mid)
                corners.append(0.5 * (lo + hi))
        square = [math.pi / 4.0 + k * math.pi / 2.0 for k in range(4)]
        angles = np.r_[np.linspace(0.0, 2.0 * np.pi, HOLE_SLICES, endpoint=False), corners, square] % (2.0 * np.pi)
        angles = np.sort(angles)
        keep = np.r_[True, np.diff(angles) > 1e-4]  # drop near-duplicates (degenerate wedges)
        out: F64 = angles[keep]
        if out[-1] > 2.0 * np.pi - 1e-4:
            out = out[:-1]
        return out

    def wedges_mm(self) -> list[F64]:
        """The board's convex pieces around the hole: (10, 3) vertices each, relative to the hole's centre."""
        angles = self._wedge_angles()
        p, ch, chz, s = self.depth_mm, self.chamfer_mm, self.chamfer_height_mm, self.square_mm
        out = []
        for i in range(len(angles)):
            pts = []
            for t in (angles[i], angles[(i + 1) % len(angles)]):
                u = np.array([math.cos(t), math.sin(t)])
                wall = float(self.hole_radial_mm(t))
                top = float(self.hole_radial_mm(t, ch))
                edge = u * s / float(np.max(np.abs(u)))  # where the ray leaves the square
                pts += [(*(wall * u), 0.0), (*(wall * u), p - chz), (*(top * u), p), (*edge, 0.0), (*edge, p)]
            out.append(np.array(pts))
        return out

    # ---- the Task API ---------------------------------------------------------------------------
    def assets_xml(self) -> str:
        wedges = "".join(
            f'<mesh name="hole_wedge{i}" vertex="{values(w * MM)}"/>' for i, w in enumerate(self.wedges_mm())
        )
        return self.flower.asset_xml("flower") + wedges

    def bodies_xml(self) -> str:
        f = self.flower
        z = (self.depth_mm + 0.5 * f.block_height_mm) * MM
        hx, hy = self.hole_mm
        s, p = self.square_mm, self.depth_mm
        (x0, x1), (y0, y1) = self.board_x_mm, self.board_y_mm
        board = "".join(
            f'<geom name="hole_wedge{i}" type="mesh" mesh="hole_wedge{i}" pos="{values((hx * MM, hy * MM, 0.0))}" '
            f'rgba="{values(BOARD_RGBA)}" {BOARD_FRICTION}/>'
            for i in range(len(self._wedge_angles()))
        )
        # The rest of the board: four boxes round the hole's square (left and right span the full depth).
        boxes = (
            ("board_left", (x0, y0), (hx - s, y1)),
            ("board_right", (hx + s, y0), (x1, y1)),
            ("board_front", (hx - s, y0), (hx + s, hy - s)),
            ("board_back", (hx - s, hy + s), (hx + s, y1)),
        )
        for name, (ax, ay), (bx, by) in boxes:
            half = (0.5 * (bx - ax) * MM, 0.5 * (by - ay) * MM, 0.5 * p * MM)
            centre = (0.5 * (ax + bx) * MM, 0.5 * (ay + by) * MM, 0.5 * p * MM)
            board += (
                f'<geom name="{name}" type="box" size="{values(half)}" pos="{values(centre)}" '
                f'rgba="{values(BOARD_RGBA)}" {BOARD_FRICTION}/>'
            )
        return (
            f'<body name="flower" pos="0 0 {values(z)}"><freejoint name="flower"/>'
            f"{f.geom_xml('flower', 'flower', extra=BLOCK_FRICTION)}</body>{board}"
        )

    def bind(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        super().bind(model, data)
        # MuJoCo's multi-point convex collision (on by default) sometimes gave the flat bottom resting on
        # the wedges contacts with flipped normals, and the solver launched the block (3 of 80 random
        # rests by the hole, up to 0.6 m/s); with one point per geom pair, 0 of 80 and half the cost. The
        # block has N+1 geoms, so it still rests on many points. This world's model only.
        model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_MULTICCD)
        self._qpos, self._dof = self._joint_adr("flower")

    def reset(self, rng: np.random.Generator) -> None:
        clear = self.flower.outer_radius_mm + self.hole_radius_mm + self.start_gap_mm
        for _ in range(1000):  # rejection: the block's outline clear of the hole's
            xy = np.array([rng.uniform(*self.start_x_mm), rng.uniform(*self.start_y_mm)])
            if float(np.hypot(*(xy - self.hole_mm))) >= clear:
                break
        else:  # pragma: no cover - __init__ checked that the far corner is clear
            raise RuntimeError(f"{self.name}: no start clear of the hole")
        self.start_mm = xy
        self.start_yaw = float(rng.uniform(-math.pi, math.pi))
        self.place_block(xy, self.start_yaw)

    def place_block(self, xy_mm: npt.ArrayLike, yaw: float = 0.0, z_mm: float | None = None) -> None:
        """Put the block at `xy_mm`, `yaw`, at rest on the board (or its centre at `z_mm` above the
        table); the world runs mj_forward after (tests, demos)."""
        x, y = np.asarray(xy_mm, dtype=np.float64)
        z = self.depth_mm + 0.5 * self.flower.block_height_mm if z_mm is None else z_mm
        q = self.data.qpos
        q[self._qpos : self._qpos + 7] = (x * MM, y * MM, z * MM, *yaw_quat(yaw))
        self.data.qvel[self._dof : self._dof + 6] = 0.0

    def block_pose(self) -> tuple[F64, float, float]:
        """(centre (3,) mm above the table, yaw rad, tilt rad) of the block, from qpos."""
        return free_pose(self.data.qpos[self._qpos : self._qpos + 7])

    def support_margin_mm(self, xy_mm: npt.ArrayLike, yaw: float) -> float:
        """How far (mm) the block's centre lies inside the convex hull of its footprint's part on the
        board (outside the hole's top outline), at `xy_mm`, `yaw`: > 0 it rests flat, < 0 it tips in."""
        f = self.flower
        centre = np.asarray(xy_mm, dtype=np.float64)
        g = np.arange(-f.outer_radius_mm, f.outer_radius_mm + 1e-9, 0.5)
        pts = centre + np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
        on_board = (f.sdf_mm(pts, centre, yaw) <= 0.0) & (
            f.sdf_mm(pts, self.hole_mm, self.hole_yaw) >= self.clearance_mm + self.chamfer_mm
        )
        hull = _convex_hull(pts[on_board])
        if len(hull) < 3:
            return -math.inf
        edges = np.roll(hull, -1, axis=0) - hull
        normals = np.stack([edges[:, 1], -edges[:, 0]], -1) / np.linalg.norm(edges, axis=-1, keepdims=True)
        return float(np.min(np.sum((hull - centre) * normals, axis=-1)))  # counter-clockwise hull: outward normals

    def yaw_error(self, yaw: float) -> float:
        """Hole yaw minus block yaw (rad), modulo the flower's symmetry: the turn that aligns it."""
        return wrap_period(self.hole_yaw - yaw, self.flower.period_rad)

    def info(self) -> dict[str, float]:
        pos, yaw, tilt = self.block_pose()
        bottom = float(pos[2]) - 0.5 * self.flower.block_height_mm
        return {
            "xy_error_mm": float(np.hypot(*(pos[:2] - self.hole_mm))),
            "yaw_error_deg": math.degrees(self.yaw_error(yaw)),
            "sink_mm": self.depth_mm - bottom,  # 0 on the board, the board's depth when in the hole
            "tilt_deg": math.degrees(tilt),
        }

    def success(self) -> bool:
        i = self.info()
        return (
            i["sink_mm"] >= self.depth_mm - self.sink_tolerance_mm
            and i["tilt_deg"] <= self.tilt_tolerance_deg
            and i["xy_error_mm"] <= self.xy_tolerance_mm
            and abs(i["yaw_error_deg"]) <= self.yaw_tolerance_deg
        )


__all__ = ["ShapeInsert"]
