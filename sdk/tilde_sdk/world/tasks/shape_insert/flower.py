"""The Shape Insert block: a flower of upright discs (`FlowerSpec`), and angles modulo its symmetry.

See task.py for why the flower is made of discs and what its outline guarantees (star-shaped about
its centre).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from ...mjcf import MM, values
from ..base import ObjectSpec, Shape

F64 = npt.NDArray[np.float64]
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
            out.append(f'<mesh name="{prefix}_{self.name}_disc{i}" vertex="{values(verts)}"/>')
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
                f'<geom name="{g}" type="mesh" mesh="{prefix}_{self.name}_disc{i}" pos="{values((*(c[i] * MM), 0.0))}" '
                f'mass="{values(self.mass_g * 1e-3 * share[i])}" rgba="{values(self.rgba)}" {extra}/>'
            )
        return "".join(out)


def wrap_angle(a: float) -> float:
    """a wrapped into (-pi, pi]."""
    return math.pi - (math.pi - a) % (2.0 * math.pi)


def wrap_period(a: float, period: float) -> float:
    """a wrapped into (-period/2, period/2]."""
    h = 0.5 * period
    return h - (h - a) % period


__all__ = ["PRISM_SIDES", "FlowerSpec", "wrap_angle", "wrap_period"]
