"""Linear-delta kinematics of the DeltaHand: joint travels (mm) <-> fingertip positions (mm).

Frames, joint order and the travel sign are those of geometry.py: hand frame z up, fingertips below
the palm, joint 3f + k = tower k of finger f, more travel moves the tip down. Per tower k (unit
direction u_k, base radius r_b, platform radius r_p, leg L) the carriage joint sits at r_b u_k,
height -t_k, and the leg joins it to the platform joint at p + r_p u_k, so with d_k the horizontal
offset |(x, y) - (r_b - r_p) u_k|:

    IK: t_k = -(z + sqrt(L² - d_k²))      (the platform hangs below its carriages)
    FK: the lower intersection of the spheres of radius L around ((r_b - r_p) u_k, -t_k)

Everything is vectorised over leading batch dimensions.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from ..errors import TildeError
from .geometry import N_FINGERS, TOWERS_PER_FINGER, HandGeometry

F64 = npt.NDArray[np.float64]
N_JOINTS = N_FINGERS * TOWERS_PER_FINGER
# Rounding slack (mm, mm²) for points exactly on a limit, e.g. FK results at a stroke end.
_EPS = 1e-9


@dataclass(frozen=True)
class ReachProblem:
    """Why one fingertip target is out of reach."""

    finger: int
    point_mm: tuple[float, float, float]  # the target, hand frame
    kind: Literal["leg", "stroke"]  # a leg cannot span the distance / an actuator would leave its stroke
    joints: tuple[int, ...]  # the offending joints (3f + tower)
    travel_mm: tuple[float, float, float]  # travel each tower would need; nan where its leg cannot reach
    detail: str
    sample: tuple[int, ...] = ()  # index into the batch, () for one hand pose

    def __str__(self) -> str:
        at = f"sample {list(self.sample)}: " if self.sample else ""
        x, y, z = self.point_mm
        return f"{at}finger {self.finger} cannot reach ({x:.3f}, {y:.3f}, {z:.3f}) mm: {self.detail}"


class UnreachableError(TildeError, ValueError):
    """Fingertip targets outside the workspace. `problems` lists each; the message leads with the first."""

    def __init__(self, problems: Sequence[ReachProblem]) -> None:
        self.problems = list(problems)
        first = self.problems[0]
        more = f" (and {len(self.problems) - 1} more)" if len(self.problems) > 1 else ""
        super().__init__(f"{first}{more}")
        self.finger = first.finger
        self.point_mm = first.point_mm
        self.kind = first.kind


class FingerKinematics:
    """One delta finger in its local frame (the hand frame moved to the finger centre)."""

    def __init__(self, geometry: HandGeometry, finger: int) -> None:
        if not 0 <= finger < N_FINGERS:
            raise ValueError(f"finger must be 0..{N_FINGERS - 1}, got {finger}")
        g = geometry
        self.finger = finger
        self.leg_mm = g.leg_length_mm
        self.stroke_mm = g.stroke_mm
        self.tip_offset_mm = g.tip_offset_mm
        a = np.deg2rad(g.finger_angles_deg[finger])
        self.centre: F64 = np.array([g.finger_radius_mm * np.cos(a), g.finger_radius_mm * np.sin(a), 0.0])
        towers = np.deg2rad(np.asarray(g.tower_angles_deg[finger], dtype=np.float64))
        # Sphere centres' horizontal parts: the carriage joint minus the platform joint's offset.
        self.offsets: F64 = (g.base_radius_mm - g.platform_radius_mm) * np.stack([np.cos(towers), np.sin(towers)], -1)

    def fk(self, travel_mm: npt.ArrayLike) -> F64:
        """(..., 3) travels of towers 0..2 -> (..., 3) fingertip, local frame. No stroke check:
        measured positions may sit a little outside it."""
        t = np.asarray(travel_mm, dtype=np.float64)
        c = np.empty((*t.shape, 3))
        c[..., :2] = self.offsets
        c[..., 2] = -t
        c1, c2, c3 = c[..., 0, :], c[..., 1, :], c[..., 2, :]
        # Trilateration in the frame (ex, ey, ez) of the three centres; all radii equal L.
        e12 = c2 - c1
        d = np.linalg.norm(e12, axis=-1)
        ex = e12 / d[..., None]
        i = np.sum(ex * (c3 - c1), axis=-1)
        ey = c3 - c1 - i[..., None] * ex
        j = np.linalg.norm(ey, axis=-1)
        ey /= j[..., None]
        ez = np.cross(ex, ey)
        x = d / 2.0
        y = (i * i + j * j - 2.0 * i * x) / (2.0 * j)
        h2 = self.leg_mm**2 - x * x - y * y
        if np.any(h2 < -_EPS):
            bad = np.argwhere(h2 < -_EPS)
            raise ValueError(
                f"finger {self.finger}: travels {t[tuple(bad[0])].tolist()} mm (and {len(bad) - 1} more) give no "
                f"fingertip position: the legs cannot meet"
            )
        h = np.sqrt(np.maximum(h2, 0.0))
        # The plane of the centres is never vertical (towers apart), so ez_z != 0: take the lower point.
        h = h * -np.sign(ez[..., 2])
        p: F64 = c1 + x[..., None] * ex + y[..., None] * ey + h[..., None] * ez
        p[..., 2] -= self.tip_offset_mm
        return p

    def solve(self, tip_mm: npt.ArrayLike) -> tuple[F64, F64]:
        """(..., 3) local fingertip -> (travel (..., 3), d² (..., 3)) unchecked; travel is nan where
        d² > L² (that leg cannot reach)."""
        p = np.asarray(tip_mm, dtype=np.float64)
        d2 = np.sum((p[..., None, :2] - self.offsets) ** 2, axis=-1)
        rise = np.sqrt(np.where(d2 <= self.leg_mm**2 + _EPS, np.maximum(self.leg_mm**2 - d2, 0.0), np.nan))
        zp = p[..., 2] + self.tip_offset_mm
        travel: F64 = -(zp[..., None] + rise)
        return travel, d2

    def ik(self, tip_mm: npt.ArrayLike) -> F64:
        """(..., 3) local fingertip -> (..., 3) travels; UnreachableError outside the workspace."""
        p = np.asarray(tip_mm, dtype=np.float64)
        problems = self.check(p, p + self.centre)
        if problems:
            raise UnreachableError(problems)
        t, _ = self.solve(p)
        return np.clip(t, 0.0, self.stroke_mm)

    def check(self, tip_mm: F64, point_hand: F64 | None = None) -> list[ReachProblem]:
        """Problems of (..., 3) local fingertips; `point_hand` (same shape) is what messages quote."""
        t, d2 = self.solve(tip_mm)
        shown = tip_mm + self.centre if point_hand is None else point_hand
        leg_bad = ~np.isfinite(t)
        stroke_bad = (t < -_EPS) | (t > self.stroke_mm + _EPS)
        out: list[ReachProblem] = []
        for idx in np.argwhere(np.any(leg_bad | stroke_bad, axis=-1)):
            s = tuple(int(k) for k in idx)
            tv, dv = t[s], d2[s]
            travel = (float(tv[0]), float(tv[1]), float(tv[2]))
            base = TOWERS_PER_FINGER * self.finger
            pt = shown[s]
            point = (float(pt[0]), float(pt[1]), float(pt[2]))
            if np.any(leg_bad[s]):
                kind: Literal["leg", "stroke"] = "leg"
                ks = np.flatnonzero(leg_bad[s])
                far = ", ".join(f"{np.sqrt(dv[k]):.3f}" for k in ks)
                detail = (
                    f"the leg of joint(s) {[base + int(k) for k in ks]} would have to span {far} mm "
                    f"horizontally, longer than the {self.leg_mm:g} mm leg"
                )
            else:
                kind = "stroke"
                ks = np.flatnonzero(stroke_bad[s])
                need = ", ".join(f"joint {base + int(k)} would need {tv[k]:.3f} mm" for k in ks)
                detail = (
                    f"{need} of travel, outside the 0..{self.stroke_mm:g} mm stroke "
                    f"(all three: {', '.join(f'{v:.3f}' for v in tv)} mm)"
                )
            out.append(ReachProblem(self.finger, point, kind, tuple(base + int(k) for k in ks), travel, detail, s))
        return out


class HandKinematics:
    """FK and IK of the whole hand. Joints: (..., 12) mm (or (..., 4, 3)); tips: (..., 4, 3) mm, hand frame."""

    def __init__(self, geometry: HandGeometry | None = None) -> None:
        self.geometry = geometry if geometry is not None else HandGeometry()
        self.fingers = [FingerKinematics(self.geometry, f) for f in range(N_FINGERS)]
        self.centres: F64 = np.stack([f.centre for f in self.fingers])

    def fk(self, joints_mm: npt.ArrayLike) -> F64:
        """Fingertip positions (..., 4, 3) of joint travels (..., 12) or (..., 4, 3)."""
        j = _joints(joints_mm)
        return np.stack([fk.fk(j[..., f, :]) + fk.centre for f, fk in enumerate(self.fingers)], axis=-2)

    def ik(self, tips_mm: npt.ArrayLike) -> F64:
        """Joint travels (..., 12) of fingertips (..., 4, 3); UnreachableError (every problem) otherwise."""
        tips = _tips(tips_mm)
        problems = self._problems(tips)
        if problems:
            raise UnreachableError(problems)
        t = np.stack([fk.solve(tips[..., f, :] - fk.centre)[0] for f, fk in enumerate(self.fingers)], axis=-2)
        t = np.clip(t, 0.0, self.geometry.stroke_mm)
        return t.reshape(*t.shape[:-2], N_JOINTS)

    def workspace_check(self, tips_mm: npt.ArrayLike) -> list[ReachProblem]:
        """Every reason fingertips (..., 4, 3) are out of reach; [] when ik would succeed."""
        return self._problems(_tips(tips_mm))

    def home(self) -> F64:
        """Fingertips (4, 3) at zero travel: each at its finger centre, z = -sqrt(L² - (r_b - r_p)²) - tip offset."""
        return self.fk(np.zeros(N_JOINTS))

    def workspace_box(self, samples_per_axis: int = 21) -> tuple[F64, F64]:
        """(min, max) corners (3,) of all fingertips over a grid on the actuator cube. The box is the
        hand's workspace in the paper's sense (110 x 110 x 30 mm there)."""
        g = np.linspace(0.0, self.geometry.stroke_mm, samples_per_axis)
        cube = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 1, 3)
        tips = self.fk(np.broadcast_to(cube, (cube.shape[0], N_FINGERS, 3)))
        flat = tips.reshape(-1, 3)
        return flat.min(axis=0), flat.max(axis=0)

    def _problems(self, tips: F64) -> list[ReachProblem]:
        out: list[ReachProblem] = []
        for f, fk in enumerate(self.fingers):
            out += fk.check(tips[..., f, :] - fk.centre, tips[..., f, :])
        out.sort(key=lambda p: (p.sample, p.finger))
        return out


def _joints(joints_mm: npt.ArrayLike) -> F64:
    j = np.asarray(joints_mm, dtype=np.float64)
    if j.shape[-1:] == (N_JOINTS,):
        j = j.reshape(*j.shape[:-1], N_FINGERS, TOWERS_PER_FINGER)
    elif j.shape[-2:] != (N_FINGERS, TOWERS_PER_FINGER):
        raise ValueError(f"joints: expected shape (..., 12) or (..., 4, 3), got {j.shape}")
    if not np.all(np.isfinite(j)):
        raise ValueError("joints: not all finite")
    return j


def _tips(tips_mm: npt.ArrayLike) -> F64:
    p = np.asarray(tips_mm, dtype=np.float64)
    if p.shape[-2:] != (N_FINGERS, 3):
        raise ValueError(f"fingertips: expected shape (..., 4, 3), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("fingertips: not all finite")
    return p
