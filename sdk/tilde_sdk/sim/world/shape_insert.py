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

The expert (`ShapeInsertExpert`): pinch, turn and carry; hand over; place
------------------------------------------------------------------------
A pushed flower turns unpredictably (round petals under a round tip), and no finger can push a block
at x < -20 from behind or reach round one at the hand centre, so the expert grips it between two tips
(rubber, friction 1.0; 2-3 mm of squeeze on the 0.4 N/mm coupling, ~1 N) and moves them as one. Each
finger reaches a rounded triangle toward the hand centre: fingers 0 and 3 (the -x side) can pinch the
block across the y axis from its start to a few mm short of the hole but not at it; the diagonal pairs
(1, 3) and (0, 2) reach the hole but not the start. So:
1. plan (from the reset state): the hand-over point short of the hole, where the aligned block still
   rests flat (its centre inside the hull of what stands on the board: `support_margin_mm`) and both
   pinches reach with margin (drawn along that stretch); the turn (to the nearest symmetric orientation
   of the hole, or the other way round where that reaches too: `long_way_p`), the turn schedule
   ("turn-first", "turn-carrying", "turn-midway") and the placing pair, drawn among those that keep the
   tips in reach along the whole carry. Pinches grip across a symmetry line of the flower (apex to notch,
   or apex to apex), where the squeeze pushes through the centre and the block does not creep round.
2. carrier (0, 3): approach round the block at grasp height (3-4.5 mm below its top), squeeze, then
   carry and turn it to the hand-over point: a reference pose moves at a bounded speed and turn rate and
   each tick the grasp follows it plus a proportional and bounded integral correction on the measured
   block pose (closed loop on the world's state: slip and compliance are taken out); settle (0.4 mm,
   1.5°, or a timeout), let go.
3. placer (1, 3) or (0, 2): the same onto the hole's centre, turning the last few degrees, then let
   go: the block drops in. If it did not (`check`), squeeze again where it is and settle once more
   (`max_regrasps`).
4. back off, then go to the rest pose (experts.rest_joints).
Noise per episode: grasp height, squeeze, gap, speeds, turn rate, start delay, a sideways bow of the
carry path, where the hand-over falls, the turn's schedule and midpoint; modes (`mode_name`, e.g.
"ccw-turn-midway>pair-1-3"): turn direction x schedule x placing pair. Fingertip paths are rate-limited
in Cartesian space and converted with `HandKinematics.ik` inside the board's target limits (1-19 mm);
a finger at the edge of its reach slides along it instead of stopping.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import mujoco
import numpy as np
import numpy.typing as npt

from ...hand.geometry import N_FINGERS
from ...hand.kinematics import HandKinematics, UnreachableError
from .experts import BlockSlideExpertConfig, rest_joints
from .model import MM
from .tasks import BLOCK_FRICTION, ObjectSpec, Shape, Task, _v, _yaw_quat
from .tip_control import TipPathExpert, run_in_world
from .world import World

F64 = npt.NDArray[np.float64]
HOLE_SLICES = 48  # uniform angular steps of the wedges around the hole (plus the outline's corners)
BOARD_RGBA = (0.16, 0.22, 0.34, 1.0)  # dark slate: the light table shows through the hole
BOARD_FRICTION = 'friction="0.4 0.005 0.0001"'  # as the table's
PRISM_SIDES = 32  # the flower's discs as 32-gon prisms (see FlowerSpec.geom_xml)


@dataclass(frozen=True)
class FlowerSpec(ObjectSpec):
    """A flower-shaped block: a centre cylinder plus `petals` petal cylinders on a ring (mm, g).

    An ObjectSpec (so generic code sees a name, mass, colour and the bounding cylinder: `shape`
    "cylinder", `size_mm` (outer diameter, outer diameter, height), `sides` = petals), all derived."""

    petals: int = 5
    ring_radius_mm: float = 7.0
    petal_radius_mm: float = 4.5
    centre_radius_mm: float = 7.0
    block_height_mm: float = 16.0
    shape: Shape = field(default="cylinder", init=False)
    size_mm: tuple[float, float, float] = field(default=(0.0, 0.0, 0.0), init=False)
    sides: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        if self.petals < 2:
            raise ValueError(f"{self.name}: a flower needs at least 2 petals, got {self.petals}")
        for k in ("ring_radius_mm", "petal_radius_mm", "centre_radius_mm", "block_height_mm", "mass_g"):
            if not getattr(self, k) > 0.0:
                raise ValueError(f"{self.name}: {k} must be > 0, got {getattr(self, k)}")
        inner = math.sqrt(max(0.0, self.ring_radius_mm**2 - self.petal_radius_mm**2))
        if not inner <= self.centre_radius_mm <= self.ring_radius_mm + self.petal_radius_mm:
            raise ValueError(
                f"{self.name}: centre_radius_mm must lie in [{inner:.3g}, {self.outer_radius_mm:.3g}] "
                f"(cover the petals' inner sides, so the outline is star-shaped; not beyond the petals)"
            )
        d = 2.0 * self.outer_radius_mm
        object.__setattr__(self, "size_mm", (d, d, self.block_height_mm))
        object.__setattr__(self, "sides", self.petals)

    @property
    def outer_radius_mm(self) -> float:
        return self.ring_radius_mm + self.petal_radius_mm

    @property
    def period_rad(self) -> float:
        """The flower looks the same after a turn by this."""
        return 2.0 * math.pi / self.petals

    def discs_mm(self) -> tuple[F64, F64]:
        """(centres (N+1, 2), radii (N+1,)) of the outline's discs in the block frame: centre first."""
        a = np.arange(self.petals) * self.period_rad
        centres = np.vstack([np.zeros((1, 2)), self.ring_radius_mm * np.stack([np.cos(a), np.sin(a)], -1)])
        radii = np.r_[self.centre_radius_mm, np.full(self.petals, self.petal_radius_mm)]
        return centres, radii

    def exits_mm(self, theta: npt.ArrayLike, grow_mm: float = 0.0) -> F64:
        """(..., N+1): where rays from the centre along block-frame angles `theta` leave each disc grown
        by `grow_mm` (-inf where a ray misses it)."""
        t = np.asarray(theta, dtype=np.float64)
        u = np.stack([np.cos(t), np.sin(t)], -1)[..., None, :]  # (..., 1, 2)
        c, r = self.discs_mm()
        b = np.sum(u * c, axis=-1)
        disc = b * b - np.sum(c * c, axis=-1) + (r + grow_mm) ** 2
        out: F64 = np.where(disc >= 0.0, b + np.sqrt(np.maximum(disc, 0.0)), -np.inf)
        return out

    def radial_mm(self, theta: npt.ArrayLike, grow_mm: float = 0.0) -> F64:
        """Distance from the centre to the outline grown by `grow_mm`, along block-frame angles `theta`
        (the last exit of the ray from the union of discs: the outline is star-shaped)."""
        out: F64 = np.max(self.exits_mm(theta, grow_mm), axis=-1)
        return out

    def sdf_mm(self, points: npt.ArrayLike, centre: npt.ArrayLike, yaw: float) -> F64:
        """Signed distance (mm, exact outside) of world points (..., 2) to the outline at `centre`, `yaw`."""
        p = np.asarray(points, dtype=np.float64) - np.asarray(centre, dtype=np.float64)
        cy, sy = math.cos(yaw), math.sin(yaw)
        local = np.stack([cy * p[..., 0] + sy * p[..., 1], -sy * p[..., 0] + cy * p[..., 1]], -1)
        c, r = self.discs_mm()
        out: F64 = np.min(np.linalg.norm(local[..., None, :] - c, axis=-1) - r, axis=-1)
        return out

    def asset_xml(self, prefix: str) -> str:
        """The discs as PRISM_SIDES-gon prism meshes (see geom_xml: why not cylinders)."""
        _, r = self.discs_mm()
        a = np.arange(PRISM_SIDES) * 2.0 * np.pi / PRISM_SIDES
        h = 0.5 * self.block_height_mm * MM
        out = []
        for i, ri in enumerate(r):
            verts = [(ri * MM * math.cos(t), ri * MM * math.sin(t), z) for z in (-h, h) for t in a]
            out.append(f'<mesh name="{prefix}_{self.name}_disc{i}" vertex="{_v(verts)}"/>')
        return "".join(out)

    def geom_xml(self, name: str, prefix: str, extra: str = "") -> str:
        """The flower's geoms (`name`, then `name`_petal<i>), mass shared by volume. Prism meshes rather
        than MuJoCo cylinders: against the board's wedges, a cylinder's curved support sometimes gave a
        contact 2.8 mm deep sideways that flung the block (1 of 300 random rests by the hole; prisms 0)."""
        c, r = self.discs_mm()
        share = r**2 / np.sum(r**2)
        out = []
        for i in range(len(r)):
            g = name if i == 0 else f"{name}_petal{i - 1}"
            out.append(
                f'<geom name="{g}" type="mesh" mesh="{prefix}_{self.name}_disc{i}" pos="{_v((*(c[i] * MM), 0.0))}" '
                f'mass="{_v(self.mass_g * 1e-3 * share[i])}" rgba="{_v(self.rgba)}" {extra}/>'
            )
        return "".join(out)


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


def _wrap(a: float) -> float:
    """a wrapped into (-pi, pi]."""
    return math.pi - (math.pi - a) % (2.0 * math.pi)


def _wrap_period(a: float, period: float) -> float:
    """a wrapped into (-period/2, period/2]."""
    h = 0.5 * period
    return h - (h - a) % period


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
        wedges = "".join(f'<mesh name="hole_wedge{i}" vertex="{_v(w * MM)}"/>' for i, w in enumerate(self.wedges_mm()))
        return self.flower.asset_xml("flower") + wedges

    def bodies_xml(self) -> str:
        f = self.flower
        z = (self.depth_mm + 0.5 * f.block_height_mm) * MM
        hx, hy = self.hole_mm
        s, p = self.square_mm, self.depth_mm
        (x0, x1), (y0, y1) = self.board_x_mm, self.board_y_mm
        board = "".join(
            f'<geom name="hole_wedge{i}" type="mesh" mesh="hole_wedge{i}" pos="{_v((hx * MM, hy * MM, 0.0))}" '
            f'rgba="{_v(BOARD_RGBA)}" {BOARD_FRICTION}/>'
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
                f'<geom name="{name}" type="box" size="{_v(half)}" pos="{_v(centre)}" '
                f'rgba="{_v(BOARD_RGBA)}" {BOARD_FRICTION}/>'
            )
        return (
            f'<body name="flower" pos="0 0 {_v(z)}"><freejoint name="flower"/>'
            f"{f.geom_xml('flower', 'flower', extra=BLOCK_FRICTION)}</body>{board}"
        )

    def bind(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        super().bind(model, data)
        # MuJoCo's multi-point convex collision (on by default) sometimes gave the flat bottom resting on
        # the wedges contacts with flipped normals, and the solver launched the block (3 of 80 random
        # rests by the hole, up to 0.6 m/s); with one point per geom pair, 0 of 80 and half the cost. The
        # block has N+1 geoms, so it still rests on many points. This world's model only.
        model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_MULTICCD)
        j = self._id(mujoco.mjtObj.mjOBJ_JOINT, "flower")
        self._qpos = int(model.jnt_qposadr[j])
        self._dof = int(model.jnt_dofadr[j])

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
        q[self._qpos : self._qpos + 7] = (x * MM, y * MM, z * MM, *_yaw_quat(yaw))
        self.data.qvel[self._dof : self._dof + 6] = 0.0

    def block_pose(self) -> tuple[F64, float, float]:
        """(centre (3,) mm above the table, yaw rad, tilt rad) of the block, from qpos."""
        q = self.data.qpos[self._qpos : self._qpos + 7]
        pos: F64 = np.asarray(q[:3], dtype=np.float64) / MM
        w, x, y, z = (float(v) for v in q[3:7])
        yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        up_z = 1.0 - 2.0 * (x * x + y * y)
        return pos, yaw, math.acos(max(-1.0, min(1.0, up_z)))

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
        return _wrap_period(self.hole_yaw - yaw, self.flower.period_rad)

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


# ---- the scripted expert ------------------------------------------------------------------------
CARRIER = (0, 3)  # the first pinch: fingers 0 (hand +y side) and 3 (-y), across the block's y axis
# The second pinch, across a diagonal: (first finger, second finger) -> the nominal grasp axis (the
# world angle from the block's centre to the first finger's tip). Both reach the hole; (0, 3) does not.
PLACERS: dict[tuple[int, int], float] = {(1, 3): math.radians(40.0), (0, 2): math.radians(140.0)}
TURN_MODES = ("turn-first", "turn-carrying", "turn-midway")
STALL_S = 0.3  # a target out of reach this long: the phase gives up on it
PHASE_TIMEOUT_S = 1.0  # a release or retreat that has not got there by now (a tip sliding along its reach)
# Where a carry settles, plans keep both pinching tips in reach with this margin (centre, axis) for the
# closed loop's corrections.
PLAN_SLACK_MM = 1.0
PLAN_SLACK_DEG = 3.0
# A finger that cannot step toward its target tries the step turned by these (see _move_to).
SLIDE_TURNS_RAD = tuple(math.radians(a) for a in (0.0, 30.0, -30.0, 60.0, -60.0, 90.0, -90.0))


@dataclass(frozen=True)
class ShapeInsertExpertConfig:
    """Ranges (lo, hi) are drawn uniformly once per episode. Heights: the tips' centres this far below
    the block's top (on the board: the board's depth plus the block's height above the table)."""

    grasp_below_top_mm: tuple[float, float] = (3.0, 4.5)
    squeeze_mm: tuple[float, float] = (2.0, 3.0)  # pinch targets inside the outline: 0.8-1.2 N each (0.4 N/mm)
    gap_mm: tuple[float, float] = (3.0, 4.5)  # off the outline before squeezing, after letting go
    approach_speed_mm_s: tuple[float, float] = (35.0, 45.0)
    carry_speed_mm_s: tuple[float, float] = (14.0, 20.0)
    turn_speed_deg_s: tuple[float, float] = (45.0, 70.0)
    # The first pinch hands over short of the hole where the block, aligned, still rests flat on the
    # board (its centre at least this far inside the hull of what stands on the board:
    # ShapeInsert.support_margin_mm) and both pinches reach; where along that stretch is drawn.
    stage_support_mm: float = 2.0
    bow_mm: tuple[float, float] = (0.0, 2.0)  # the carry path bows sideways by up to this (either side)
    start_delay_s: tuple[float, float] = (0.0, 0.3)
    midway: tuple[float, float] = (0.3, 0.5)  # "turn-midway": how far along the carry the turn happens
    # Both pinches grip across a symmetry line of the flower (apex to notch, or apex to apex): a squeeze
    # there pushes through the centre, so the block does not creep round in the grasp. The carrier's
    # line at the hand-over within `final_axis_deg` of the y axis, the placer's within
    # `placer_window_deg` of its nominal diagonal.
    placer_window_deg: float = 20.0
    long_way_p: float = 0.5  # where both ways round reach, the chance of the longer one
    turn_modes: tuple[str, ...] = TURN_MODES
    placers: tuple[tuple[int, int], ...] = tuple(PLACERS)
    final_axis_deg: float = 12.0
    settle_xy_mm: float = 0.4  # a carry ends with the block's centre within this of its aim...
    settle_yaw_deg: float = 1.5  # ...and its yaw within this of the hole's (modulo the symmetry)...
    settle_timeout_s: float = 0.8  # ...or this long after the reference got there
    check_s: float = 0.3  # after letting go over the hole: wait this long, then check it dropped
    max_regrasps: int = 2  # it did not: squeeze again where it is and settle once more, this often
    retreat_mm: float = 6.0
    home_after: bool = True
    rest_out_mm: float = 8.0  # the rest pose (experts.rest_joints): tips this far out from home...
    rest_z_mm: float = -45.0  # ...at this height

    def __post_init__(self) -> None:
        ranges = (
            "grasp_below_top_mm",
            "squeeze_mm",
            "gap_mm",
            "approach_speed_mm_s",
            "carry_speed_mm_s",
            "turn_speed_deg_s",
            "bow_mm",
            "start_delay_s",
            "midway",
        )
        for f in ranges:
            lo, hi = getattr(self, f)
            if not 0.0 <= lo <= hi:
                raise ValueError(f"{f}: need 0 <= lo <= hi, got {(lo, hi)}")
        if not 0.0 <= self.placer_window_deg <= 45.0:
            raise ValueError(f"placer_window_deg must lie in [0, 45], got {self.placer_window_deg}")
        for f in ("approach_speed_mm_s", "carry_speed_mm_s", "turn_speed_deg_s", "squeeze_mm", "gap_mm"):
            if getattr(self, f)[0] <= 0.0:
                raise ValueError(f"{f}: must be > 0")
        if self.midway[1] >= 1.0:
            raise ValueError("midway must lie inside (0, 1)")
        if not 0.0 <= self.long_way_p <= 1.0:
            raise ValueError(f"long_way_p must be a probability, got {self.long_way_p}")
        if not self.turn_modes or set(self.turn_modes) - set(TURN_MODES):
            raise ValueError(f"turn_modes must be a non-empty subset of {TURN_MODES}, got {self.turn_modes}")
        if not self.placers or set(self.placers) - set(PLACERS):
            raise ValueError(f"placers must be a non-empty subset of {tuple(PLACERS)}, got {self.placers}")
        if self.final_axis_deg < 0.0 or self.settle_xy_mm <= 0.0 or self.settle_yaw_deg <= 0.0:
            raise ValueError("final_axis_deg >= 0, settle tolerances > 0")
        if self.stage_support_mm < 0.0:
            raise ValueError("stage_support_mm >= 0")
        if self.max_regrasps < 0 or self.retreat_mm < 0.0 or self.settle_timeout_s <= 0.0 or self.check_s < 0.0:
            raise ValueError("max_regrasps >= 0, retreat_mm >= 0, settle_timeout_s > 0, check_s >= 0")

    def rest_joints(self, kinematics: HandKinematics | None = None) -> F64:
        """The rest pose the episodes start and end at (experts.rest_joints with this rest)."""
        return rest_joints(BlockSlideExpertConfig(rest_out_mm=self.rest_out_mm, rest_z_mm=self.rest_z_mm), kinematics)


@dataclass(frozen=True)
class TurnPlan:
    """The episode's plan. The first pinch (CARRIER) turns the block by `turn_rad` (to the hole's yaw
    plus k periods) on `schedule` while carrying it to the hand-over point, its grasp axis (the world
    angle from the block's centre to finger 0's tip) ending at `final_axis_rad`; the second pinch
    (`placer`, at `placer_axis_rad`) takes it over the hole and lets go."""

    turn_rad: float
    schedule: str
    final_axis_rad: float
    midway: float
    placer: tuple[int, int]
    placer_axis_rad: float

    @property
    def name(self) -> str:
        turn = "ccw" if self.turn_rad >= 0.0 else "cw"
        return f"{turn}-{self.schedule}>pair-{self.placer[0]}-{self.placer[1]}"


@dataclass
class _Grip:
    """A pinch while it holds: where the block sat in it when gripped, and the grasp now."""

    fingers: tuple[int, int]
    axis: float  # world angle from the block's centre to the first finger's tip
    start: F64 = field(default_factory=lambda: np.zeros(2))  # block centre when gripped
    aim: F64 = field(default_factory=lambda: np.zeros(2))  # where the carry takes it
    yaw0: float = 0.0  # block yaw when gripped
    beta: float = 0.0  # block yaw minus grasp axis (constant while it holds)
    r0: float = 0.0  # the first and second finger's distances from the grasp centre
    r1: float = 0.0
    turn: float = 0.0  # the turn to make
    centre_now: F64 = field(default_factory=lambda: np.zeros(2))
    axis_now: float = 0.0


class ShapeInsertExpert(TipPathExpert):
    """The Shape Insert demonstrator for one episode. Build it after `world.reset`; call `joints(t)` (or
    `pose(t)`, the same as a list, for `ScriptedOperator.play`) with time since the episode started.
    Thread-safe: the operator's thread calls it while the world steps in another.

    Phases: wait, approach, squeeze, carry, release (the first pinch, to the hand-over point), then
    approach, squeeze, carry, release, check (the second pinch, over the hole; back to squeeze when the
    block did not drop), retreat, home, hold. `pinch` is 0 or 1: which pinch the phase belongs to."""

    def __init__(
        self,
        world: World,
        rng: np.random.Generator,
        config: ShapeInsertExpertConfig | None = None,
        start_joints_mm: npt.ArrayLike | None = None,
    ) -> None:
        self.task = task = self._bind(world, ShapeInsert)
        self.flower = task.flower
        self.c = c = config if config is not None else ShapeInsertExpertConfig()
        self._rng = rng

        def u(r: tuple[float, float]) -> float:
            return float(rng.uniform(*r))

        top = task.depth_mm + self.flower.block_height_mm - world.palm_height_mm  # the block's top, hand z
        self.grasp_z = top - u(c.grasp_below_top_mm)
        self.squeeze = u(c.squeeze_mm)
        self.gap = u(c.gap_mm)
        self.approach_speed = u(c.approach_speed_mm_s)
        self.carry_speed = u(c.carry_speed_mm_s)
        self.turn_speed = math.radians(u(c.turn_speed_deg_s))
        stage_pick = float(rng.uniform())
        self.bow = u(c.bow_mm) * float(rng.choice([-1.0, 1.0]))
        self.delay = u(c.start_delay_s)
        self.swing = float(rng.choice([-1.0, 1.0]))  # the side to go round the block where both are as near
        start = c.rest_joints(self.kin) if start_joints_mm is None else np.asarray(start_joints_mm, dtype=np.float64)
        self._joints: F64 = start.reshape(3 * N_FINGERS).copy()
        self._cmd: F64 = self.kin.fk(self._joints)  # the commanded fingertips (4, 3), rate-limited
        self._rest_tips: F64 = self.kin.fk(c.rest_joints(self.kin))
        self.hole: F64 = task.hole_mm.copy()
        b, yaw = self._block()
        to = self.hole - b
        self.d_carry: F64 = to / max(float(np.linalg.norm(to)), 1e-9)
        self.stage_dist, self._final_axes, self._placers = self._choose_stage(
            self._stage_distance(c.stage_support_mm), stage_pick
        )
        self.stage: F64 = self.hole - self.stage_dist * self.d_carry
        self.pinch = 0
        self.plan = self._plan(b, yaw, u(c.midway))
        self._yaw_goal = yaw + self.plan.turn_rad  # the orientation the plan turns to (hole + k periods)
        self.phase = "wait"
        self.regrasps = 0
        self._t_phase = 0.0
        self._grip = _Grip(CARRIER, self.plan.final_axis_rad - self.plan.turn_rad)
        self._p_move = 0.0  # the carry's progress: translation and rotation, 0..1 each
        self._p_turn = 0.0
        self._corr: F64 = np.zeros(3)  # integral corrections (x, y mm; yaw rad)
        self._parked: F64 = self._rest_tips.copy()  # where fingers out of the current pinch wait
        self._retreat_from: F64 = np.zeros((2, 3))
        self._flips = 0  # approach: times the way round was switched after getting stuck

    # ---- geometry ---------------------------------------------------------------------------
    def _block(self) -> tuple[F64, float]:
        with self.world.lock:
            pos, yaw, _ = self.task.block_pose()
        return pos[:2].copy(), yaw

    def _touch(self, yaw: float, angle: float) -> float:
        """How far from the block's centre a fingertip's centre touches its side, along world `angle`."""
        return float(self.flower.radial_mm(angle - yaw, self.tip_r))

    def _pinch_tips(self, centre: F64, yaw: float, axis: float, inset: float) -> F64:
        """(2, 3) tips of a pinch's two fingers across `axis`, `inset` mm inside touching (negative: off it)."""
        out = []
        for a in (axis, axis + math.pi):
            r = self._touch(yaw, a) - inset
            out.append((centre[0] + r * math.cos(a), centre[1] + r * math.sin(a), self.grasp_z))
        return np.array(out)

    def _around(self, p: F64, target: F64, centre: F64, yaw: float) -> F64:
        """The next point (2,) from `p` toward `target` that keeps a tip clear of the block: straight
        where that is clear, else along its outline (the side nearer the target, or the episode's)."""
        clear = self.tip_r + 1.5
        to = target - p
        L = float(np.linalg.norm(to))
        if L < 1e-6:
            return target
        u = to / L
        rel = p - centre
        g = rel / max(float(np.linalg.norm(rel)), 1e-9)  # outward (the outline is star-shaped)
        here = float(self.flower.sdf_mm(p, centre, yaw))
        tang = np.array([-g[1], g[0]])
        along = float(tang @ u)
        sign = self.swing if abs(along) < 0.2 else math.copysign(1.0, along)
        if here < clear - 0.5 and float(to @ g) < L - 1e-6:  # too close and not heading out: out first
            out: F64 = p + (clear + 0.5 - here) * g + 1.0 * sign * tang
            return out
        ahead = p + u * np.linspace(0.0, min(L, 6.0), 7)[:, None]
        if float(np.min(self.flower.sdf_mm(ahead, centre, yaw))) >= clear:
            return target
        step: F64 = p + 4.0 * sign * tang + max(0.0, clear + 0.5 - here) * g
        return step

    def _tips_with(self, fingers: tuple[int, int], pair: F64, others: F64 | None = None) -> F64:
        tips = (self._rest_tips if others is None else others).copy()
        tips[list(fingers)] = pair
        return tips

    # ---- the plan ---------------------------------------------------------------------------
    def _reference(self, start: F64, aim: F64, p_move: float) -> F64:
        """The carry reference's block centre at progress `p_move` (a path that may bow sideways)."""
        d = aim - start
        n = np.array([-d[1], d[0]]) / max(float(np.linalg.norm(d)), 1e-9)
        bow = self.bow if self.pinch == 0 else 0.0
        out: F64 = start + p_move * d + bow * math.sin(math.pi * p_move) * n
        return out

    @staticmethod
    def _progress_path(schedule: str, midway: float, k: int = 10) -> list[tuple[float, float]]:
        """Samples (p_move, p_turn) along a schedule."""
        s = [float(v) for v in np.linspace(0.0, 1.0, k + 1)]
        if schedule == "turn-first":
            return [(0.0, v) for v in s] + [(v, 1.0) for v in s]
        if schedule == "turn-carrying":
            return [(v, v) for v in s]
        m = midway
        return [(m * v, 0.0) for v in s] + [(m, v) for v in s] + [(m + (1.0 - m) * v, 1.0) for v in s]

    def _stage_distance(self, margin: float) -> float:
        """The nearest distance short of the hole (along the carry) where the aligned block rests flat
        with `margin` to spare."""
        for dist in np.arange(2.0, 3.0 * self.flower.outer_radius_mm, 0.5):
            xy = self.hole - float(dist) * self.d_carry
            if self.task.support_margin_mm(xy, self.task.hole_yaw) >= margin:
                return float(dist)
        return 3.0 * self.flower.outer_radius_mm

    def _reach_ok(self, tips: F64) -> npt.NDArray[np.bool_]:
        """(..., 4, 3) fingertip sets -> (...,): every joint within the board's target limits."""
        lo, hi = self.limits
        ok = np.ones(tips.shape[:-2], dtype=bool)
        for f, fk in enumerate(self.kin.fingers):
            t, _ = fk.solve(tips[..., f, :] - fk.centre)
            ok &= np.all(np.isfinite(t) & (t >= lo - 1e-9) & (t <= hi + 1e-9), axis=-1)
        return ok

    def _symmetry_lines(self, near: float, within_deg: float) -> list[float]:
        """World angles of the flower's symmetry lines (apex or notch directions) at the hole's yaw, within
        `within_deg` of `near`: where a pinch pushes through the centre."""
        step = math.pi / self.flower.petals
        lines = [self.task.hole_yaw + k * step for k in range(2 * self.flower.petals)]
        return sorted(near + _wrap(a - near) for a in lines if abs(math.degrees(_wrap(a - near))) <= within_deg + 1e-9)

    def _choose_stage(
        self, nearest: float, pick: float
    ) -> tuple[float, list[float], list[tuple[tuple[int, int], float]]]:
        """(distance short of the hole, the carrier's final axes in reach there, the placers (pair, axis)
        that reach from there to the hole) of the hand-over point. Of the distances from `nearest` (where
        the block still rests flat) back, those where the carrier and a placer both reach with the
        closed loop's margins form a run; the point sits at `pick` (0..1) along its middle half, away
        from both ends (the carrier's reach ends toward the hole, the placers' away from it)."""
        c = self.c
        goal = self.task.hole_yaw  # any of its symmetric orientations: the same contacts
        axes = self._symmetry_lines(math.pi / 2.0, c.final_axis_deg)
        placer_axes = [
            (pair, a) for pair in c.placers for a in self._symmetry_lines(PLACERS[pair], c.placer_window_deg)
        ]
        twist = np.radians([-6.0, 6.0, -6.0, 6.0])  # the placer turns the last few degrees
        Stage = tuple[float, list[float], list[tuple[tuple[int, int], float]]]
        runs: list[list[Stage]] = [[]]
        for dist in nearest + np.arange(0.0, 15.01, 0.5):
            stage = self.hole - float(dist) * self.d_carry
            one = (stage[None], np.array([goal]))
            ok_axes = [a for a in axes if self._pinches_ok(CARRIER, *one, np.array([a]), slack=True)]
            xy = np.array([stage, stage, self.hole, self.hole])
            placers = [
                (pair, a) for pair, a in placer_axes if self._pinches_ok(pair, xy, goal + twist, a + twist, slack=True)
            ]
            if ok_axes and placers:
                runs[-1].append((float(dist), ok_axes, placers))
            elif runs[-1]:
                runs.append([])
        run = max(runs, key=len)
        if not run:  # nothing reaches well: the nearest flat rest, and try anyway
            return nearest, axes or [math.pi / 2.0], placer_axes or [(c.placers[0], PLACERS[c.placers[0]])]
        i = round((0.25 + 0.5 * pick) * (len(run) - 1))
        return run[i]

    def _pinches_ok(self, fingers: tuple[int, int], xy: F64, yaw: F64, axis: F64, slack: bool = False) -> bool:
        """Pinches at every (xy (K, 2), yaw (K,), axis (K,)) stay in reach, squeezed a mm deeper and
        opened to the gap; with `slack`, also with the centre +-PLAN_SLACK_MM off and the axis
        +-PLAN_SLACK_DEG (where a carry settles, the closed loop's corrections add up)."""
        d = PLAN_SLACK_MM if slack else 0.0
        shifts = np.array([(0.0, 0.0), (d, 0.0), (-d, 0.0), (0.0, d), (0.0, -d)])
        twists = np.radians([0.0, PLAN_SLACK_DEG, -PLAN_SLACK_DEG] if slack else [0.0])
        insets = np.array([self.squeeze + 1.0, -self.gap])
        full = (len(xy), len(shifts), len(twists), len(insets))  # (sample, shift, twist, inset)
        c = np.broadcast_to(xy[:, None, None, None, :] + shifts[None, :, None, None, :], (*full, 2))
        a = np.broadcast_to(axis[:, None, None, None] + twists[None, None, :, None], full)
        y = np.broadcast_to(yaw[:, None, None, None], full)
        tips = np.broadcast_to(self._rest_tips, (*full, N_FINGERS, 3)).copy()
        for k, off in enumerate((0.0, math.pi)):
            ang = a + off
            r = self.flower.radial_mm(ang - y, self.tip_r) - insets[None, None, None, :]
            tips[..., fingers[k], 0] = c[..., 0] + r * np.cos(ang)
            tips[..., fingers[k], 1] = c[..., 1] + r * np.sin(ang)
            tips[..., fingers[k], 2] = self.grasp_z
        return bool(np.all(self._reach_ok(tips)))

    def _carry_ok(self, turn: float, schedule: str, final_axis: float, midway: float, start: F64, yaw: float) -> bool:
        path = self._progress_path(schedule, midway)
        pm = np.array([p for p, _ in path])
        pt = np.array([q for _, q in path])
        xy = np.array([self._reference(start, self.stage, float(v)) for v in pm])
        yaws, axes = yaw + turn * pt, final_axis - turn + turn * pt
        return self._pinches_ok(CARRIER, xy, yaws, axes) and self._pinches_ok(
            CARRIER, xy[-1:], yaws[-1:], axes[-1:], slack=True
        )

    def _plan(self, start: F64, yaw: float, midway: float) -> TurnPlan:
        """Draw the turn's direction (the short way, or the long way where it reaches, with long_way_p),
        its schedule and the carrier's final axis (the most central of those in reach all along), and
        the placer (a diagonal pair that reaches from the hand-over point to the hole)."""
        c = self.c
        e = self.task.yaw_error(yaw)
        ways = [e, e - math.copysign(self.flower.period_rad, e)]
        axes = self._final_axes
        options: list[list[tuple[float, str, float]]] = []
        for turn in ways:
            per_way = []
            for schedule in c.turn_modes:
                ok = [a for a in axes if self._carry_ok(turn, schedule, a, midway, start, yaw)]
                if ok:
                    per_way.append((turn, schedule, ok[len(ok) // 2]))  # the middle: most margin either way
            options.append(per_way)
        short, long = options
        if long and (not short or self._rng.uniform() < c.long_way_p):
            turn, schedule, axis = long[int(self._rng.integers(len(long)))]
        elif short:
            turn, schedule, axis = short[int(self._rng.integers(len(short)))]
        else:  # nothing reaches all along: the short way, turning first, and let reach clip it
            turn, schedule, axis = e, "turn-first", axes[len(axes) // 2]
        placer, placer_axis = self._placers[int(self._rng.integers(len(self._placers)))]
        return TurnPlan(turn, schedule, axis, midway, placer, placer_axis)

    # ---- the controller ------------------------------------------------------------------------
    @property
    def mode_name(self) -> str:
        """The turn's direction and schedule, then the placing pair, e.g. 'cw-turn-first>pair-1-3'
        ('cw': clockwise seen from above)."""
        return self.plan.name

    def _move_to(self, tips: F64) -> None:
        """Command `tips`, each finger as far towards its target from its last command as reach allows
        (one finger at the edge of its reach does not hold the others back). A finger that cannot move
        toward its target at all slides along the edge of its reach instead: the step turned by up to
        90 degrees in the horizontal plane, the smallest turn that goes."""
        cmd = self._cmd.copy()
        for f in range(N_FINGERS):
            step = tips[f] - cmd[f]
            if float(np.linalg.norm(step)) < 1e-9:
                continue
            for turn in SLIDE_TURNS_RAD:
                cs, sn = math.cos(turn), math.sin(turn)
                turned = np.array([cs * step[0] - sn * step[1], sn * step[0] + cs * step[1], step[2]])
                fracs = (1.0, 0.5, 0.25, 0.1) if turn == 0.0 else (0.5, 0.25)
                frac = next((k for k in fracs if self._finger_ok(f, cmd[f] + k * turned)), None)
                if frac is not None:
                    cmd[f] = cmd[f] + frac * turned
                    break
        try:
            j = self.kin.ik(cmd)
        except UnreachableError:  # pragma: no cover - every finger was checked in reach
            return
        self._joints, self._cmd = j.reshape(3 * N_FINGERS), cmd

    def _finger_ok(self, f: int, tip: F64) -> bool:
        """Finger f's joints for `tip` within the board's target limits (the firmware clips beyond)."""
        fk = self.kin.fingers[f]
        t, _ = fk.solve(tip - fk.centre)
        lo, hi = self.limits
        return bool(np.all(np.isfinite(t) & (t >= lo - 1e-9) & (t <= hi + 1e-9)))

    def _at(self, tips: F64, tol: float = 0.3) -> bool:
        return float(np.max(np.linalg.norm(self._cmd - tips, axis=-1))) < tol

    def _go(self, phase: str, t: float) -> None:
        self.phase, self._t_phase, self._stalled_s = phase, t, 0.0

    def _turn_left(self, yaw: float) -> float:
        """The turn still to go to the plan's orientation (the hole's yaw plus the plan's periods)."""
        return _wrap(self._yaw_goal - yaw)

    def _pinch_fingers(self) -> tuple[int, int]:
        return CARRIER if self.pinch == 0 else self.plan.placer

    def _desired(self, t: float, dt: float) -> tuple[F64, float]:
        """(target fingertips (4, 3), speed mm/s) of the current phase; advances the phase."""
        c = self.c
        b, yaw = self._block()
        fingers = self._pinch_fingers()
        if self.phase == "wait":
            if t < self.delay:
                return self._cmd.copy(), 0.0
            self._go("approach", t)
        if self.phase == "approach":
            if self.pinch == 0:  # the axis to squeeze at: the final one less the turn still to go
                axis = self.plan.final_axis_rad - self._turn_left(yaw)
            else:
                axis = self.plan.placer_axis_rad + _wrap_period(yaw - self._yaw_goal, self.flower.period_rad)
            target = self._tips_with(fingers, self._pinch_tips(b, yaw, axis, -self.gap), self._parked)
            tips = target.copy()
            for f in range(N_FINGERS):  # a straight line could cut through the block: go round it
                tips[f, :2] = self._around(self._cmd[f, :2], target[f, :2], b, yaw)
            if self._stalled_s > 2.0 * STALL_S and self._flips < 3:  # stuck on the way: the other way round
                self.swing, self._stalled_s = -self.swing, 0.0
                self._flips += 1
            if self._at(target, 0.8) or self._stalled_s > 2.0 * STALL_S:
                self._grip = _Grip(fingers, axis)
                self._flips = 0
                self._go("squeeze", t)
            return tips, self.approach_speed
        if self.phase == "squeeze":
            axis = self._grip.axis
            target = self._tips_with(fingers, self._pinch_tips(b, yaw, axis, self.squeeze), self._parked)
            if (self._at(target, 0.3) and t - self._t_phase > 0.2) or t - self._t_phase > 1.0:
                # Gripped: the block now turns and moves with the grasp. Keep where it sits in it.
                aim = self.stage if self.pinch == 0 else self.hole
                turn = self._turn_left(yaw) if self.pinch == 0 else self.task.yaw_error(yaw)
                self._grip = _Grip(
                    fingers,
                    axis,
                    start=b.copy(),
                    aim=aim.copy(),
                    yaw0=yaw,
                    beta=yaw - axis,
                    r0=self._touch(yaw, axis) - self.squeeze,
                    r1=self._touch(yaw, axis + math.pi) - self.squeeze,
                    turn=turn,
                    centre_now=b.copy(),
                    axis_now=axis,
                )
                self._p_move = self._p_turn = 0.0
                self._corr = np.zeros(3)
                self._go("carry", t)
            return target, 0.5 * self.approach_speed
        if self.phase == "carry":
            return self._carry(t, dt, b, yaw)
        if self.phase == "release":
            g = self._grip
            target = self._tips_with(fingers, self._pinch_tips(b, yaw, g.axis_now, -self.gap), self._parked)
            if self._at(target) or self._stalled_s > STALL_S or t - self._t_phase > PHASE_TIMEOUT_S:
                if self.pinch == 0:  # hand over: the carrier's fingers wait where they let go
                    self._parked = self._cmd.copy()
                    for f in set(CARRIER) - set(self.plan.placer):
                        self._parked[f] = self._rest_tips[f]  # ...but the one not placing goes to rest
                    self.pinch = 1
                    self._go("approach", t)
                else:
                    self._go("check", t)
            return target, 0.5 * self.approach_speed
        if self.phase == "check":
            if t - self._t_phase < c.check_s:
                return self._cmd.copy(), 0.0
            if self.task.success() or self.regrasps >= c.max_regrasps:
                self._retreat_from = self._cmd[list(fingers)].copy()
                self._go("retreat", t)
            else:  # it did not drop: squeeze again where it is and settle it once more
                self.regrasps += 1
                self._grip = _Grip(fingers, self._grip.axis_now + _wrap(yaw - self._grip.yaw0 - self._grip.turn))
                self._go("squeeze", t)
            return self._cmd.copy(), 0.0
        if self.phase == "retreat":
            tips = self._cmd.copy()
            idx = list(fingers)
            g = self._grip
            u = np.array([math.cos(g.axis_now), math.sin(g.axis_now)])
            tips[idx[0], :2] = self._retreat_from[0, :2] + c.retreat_mm * u
            tips[idx[1], :2] = self._retreat_from[1, :2] - c.retreat_mm * u
            tips[idx, 2] = c.rest_z_mm
            if self._at(tips, 0.2) or self._stalled_s > STALL_S or t - self._t_phase > PHASE_TIMEOUT_S:
                self._go("home" if c.home_after else "hold", t)
            return tips, self.approach_speed
        if self.phase == "home":
            if self._at(self._rest_tips, 0.2) or self._stalled_s > STALL_S or t - self._t_phase > 2.0 * PHASE_TIMEOUT_S:
                self._go("hold", t)
            return self._rest_tips.copy(), self.approach_speed
        return self._cmd.copy(), 0.0

    def _carry(self, t: float, dt: float, b: F64, yaw: float) -> tuple[F64, float]:
        """Move the reference along the schedule; set the grasp from it, closed loop on the block."""
        c, g, plan = self.c, self._grip, self.plan
        dist = max(float(np.linalg.norm(g.aim - g.start)), 1e-6)
        step_m = self.carry_speed * dt / dist
        step_t = self.turn_speed * dt / max(abs(g.turn), 1e-6)
        schedule = plan.schedule if self.pinch == 0 else "turn-carrying"
        if schedule == "turn-first":
            if self._p_turn < 1.0:
                self._p_turn = min(1.0, self._p_turn + step_t)
            else:
                self._p_move = min(1.0, self._p_move + step_m)
        elif schedule == "turn-carrying":
            step = min(step_m, step_t)  # both finish together
            self._p_move = min(1.0, self._p_move + step)
            self._p_turn = min(1.0, self._p_turn + step)
        elif self._p_move < plan.midway or self._p_turn >= 1.0:
            self._p_move = min(1.0, self._p_move + step_m)
        else:
            self._p_turn = min(1.0, self._p_turn + step_t)
        xy_ref = self._reference(g.start, g.aim, self._p_move)
        yaw_ref = g.yaw0 + g.turn * self._p_turn
        # Closed loop on the measured block pose: proportional plus a bounded integral, which takes out
        # slip in the grasp and the tips' compliance.
        e_xy = xy_ref - b
        e_yaw = _wrap(yaw_ref - yaw)
        self._corr[:2] = np.clip(self._corr[:2] + 4.0 * e_xy * dt, -3.0, 3.0)
        self._corr[2] = float(np.clip(self._corr[2] + 4.0 * e_yaw * dt, -0.25, 0.25))
        centre = xy_ref + 0.5 * e_xy + self._corr[:2]
        axis = yaw_ref - g.beta + 0.5 * e_yaw + float(self._corr[2])
        g.centre_now, g.axis_now = centre, axis
        u = np.array([math.cos(axis), math.sin(axis)])
        pair = np.array([(*(centre + g.r0 * u), self.grasp_z), (*(centre - g.r1 * u), self.grasp_z)])
        done = self._p_move >= 1.0 and self._p_turn >= 1.0
        settled = (
            float(np.linalg.norm(g.aim - b)) <= c.settle_xy_mm
            and abs(math.degrees(self.task.yaw_error(yaw))) <= c.settle_yaw_deg
        )
        late = t - self._t_phase > dist / self.carry_speed + abs(g.turn) / self.turn_speed + c.settle_timeout_s
        if done and (settled or late):
            self._go("release", t)
        return self._tips_with(g.fingers, pair, self._parked), 1.5 * self.carry_speed + 3.0


def run_shape_expert_in_world(
    world: World,
    rng: np.random.Generator,
    duration_s: float = 9.0,
    dt: float = 0.02,
    joint_speed_mm_s: float = 28.0,
    config: ShapeInsertExpertConfig | None = None,
) -> tuple[bool, ShapeInsertExpert]:
    """One Shape Insert episode without boards from the rest pose (`tip_control.run_in_world`)."""
    c = config if config is not None else ShapeInsertExpertConfig()
    return run_in_world(
        world, rng, lambda w, r, s: ShapeInsertExpert(w, r, c, s), c.rest_joints(world.kinematics), duration_s, dt,
        joint_speed_mm_s,
    )  # fmt: skip


__all__ = [
    "CARRIER",
    "PLACERS",
    "FlowerSpec",
    "ShapeInsert",
    "ShapeInsertExpert",
    "ShapeInsertExpertConfig",
    "TurnPlan",
    "run_shape_expert_in_world",
]
