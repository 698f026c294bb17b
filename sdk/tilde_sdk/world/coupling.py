"""The compliant, force-limited coupling of each simulated fingertip to its FK target.

Each fingertip is a sphere on three slide joints (x, y, z, hand frame) and each joint has a MuJoCo
position servo: force = clip(kp (target - q) - kv q', ±force_limit). Together that is a spring-damper
pulling the tip toward the FK of the measured joints, like the soft finger's links: in free space
the tip settles on the target (gravity is compensated, so no sag); against an obstacle it presses
with a force that grows 0.4 N per mm of blocked travel and stops at the limit instead of growing
without bound, as kinematic mocap would. The limit is per axis (a box): a tip pushing straight down
or sideways presses with at most force_limit_n, diagonally at most sqrt(3) times that.

Why these defaults (model.CouplingConfig):
- kp 400 N/m: the paper's finger gives 4.51 N laterally at 10 mm actuation, i.e. ~0.45 N/mm.
- force_limit 4.5 N: that same lateral force, the most a finger was measured to exert.
- kv critical for a 10 g tip (4 N s/m): settles in ~20 ms, well inside the 20 ms control period.
The implicitfast integrator takes kv implicitly, so the 1 ms step stays stable.

The servo target itself slews toward the commanded one at max_speed_mm_s (250 mm/s, faster than
the real fingertip moves, so FK of measured joints is followed as is): a spring saturated against
a far target would otherwise accelerate the tip into an obstacle at metres per second, and the
impact, not the spring, would set the contact force.
"""

from __future__ import annotations

import mujoco
import numpy as np
import numpy.typing as npt

from ..hand.geometry import N_FINGERS
from .mjcf import MM

F64 = npt.NDArray[np.float64]


class FingertipCoupling:
    """The four fingertip servos of a compiled world model. Positions are hand frame, mm."""

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        home_mm: F64,
        palm_height_mm: float,
        max_speed_mm_s: float = float("inf"),
    ) -> None:
        self.model = model
        self.data = data
        self.max_speed_mm_s = float(max_speed_mm_s)
        self.home_mm: F64 = np.asarray(home_mm, dtype=np.float64).reshape(N_FINGERS, 3).copy()
        self.palm_mm = float(palm_height_mm)
        name = mujoco.mj_name2id
        jt, act, body, geom = (mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_ACTUATOR, mujoco.mjtObj.mjOBJ_BODY,
                               mujoco.mjtObj.mjOBJ_GEOM)  # fmt: skip
        axes = "xyz"
        self.qpos_adr = np.array(
            [[model.jnt_qposadr[name(model, jt, f"tip{f}_{a}")] for a in axes] for f in range(N_FINGERS)]
        )
        self.qvel_adr = np.array(
            [[model.jnt_dofadr[name(model, jt, f"tip{f}_{a}")] for a in axes] for f in range(N_FINGERS)]
        )
        self.act_ids = np.array([[name(model, act, f"tip{f}_{a}") for a in axes] for f in range(N_FINGERS)])
        self.body_ids = np.array([name(model, body, f"tip{f}") for f in range(N_FINGERS)])
        self.geom_ids = np.array([name(model, geom, f"tip{f}") for f in range(N_FINGERS)])
        lim = model.actuator_forcerange[self.act_ids.ravel()]
        self.force_limit_n = float(np.min(lim[:, 1]))
        self._goal_mm: F64 = self.positions_mm()  # the commanded targets; ctrl slews toward them

    # ---- targets and state ------------------------------------------------------------
    def set_targets(self, tips_mm: npt.ArrayLike) -> None:
        """Commanded targets: fingertip centres (4, 3), hand frame mm. The servos' own targets
        reach them at up to max_speed_mm_s (advance())."""
        t = np.asarray(tips_mm, dtype=np.float64).reshape(N_FINGERS, 3)
        if not np.all(np.isfinite(t)):
            raise ValueError("fingertip targets: not all finite")
        self._goal_mm = t.copy()

    def targets_mm(self) -> F64:
        """The commanded targets (4, 3), mm."""
        return self._goal_mm.copy()

    def servo_targets_mm(self) -> F64:
        """The servos' present (slewed) targets (4, 3), mm."""
        out: F64 = self.data.ctrl[self.act_ids.ravel()].reshape(N_FINGERS, 3) / MM + self.home_mm
        return out

    def _set_ctrl(self, tips_mm: F64) -> None:
        self.data.ctrl[self.act_ids.ravel()] = ((tips_mm - self.home_mm) * MM).ravel()

    def settled(self) -> bool:
        """Whether the servo targets have reached the commanded ones."""
        return bool(np.allclose(self.servo_targets_mm(), self._goal_mm, rtol=0.0, atol=1e-9))

    def advance(self, dt: float) -> None:
        """Move each servo target toward its commanded one by at most max_speed_mm_s * dt."""
        now = self.servo_targets_mm()
        delta = self._goal_mm - now
        dist = np.linalg.norm(delta, axis=-1, keepdims=True)
        step = self.max_speed_mm_s * dt
        scale = np.where(dist > step, step / np.maximum(dist, 1e-12), 1.0)
        self._set_ctrl(now + delta * scale)

    def place(self, tips_mm: npt.ArrayLike) -> None:
        """Put the tips exactly at `tips_mm` at rest, targets too (a reset, not physics)."""
        t = np.asarray(tips_mm, dtype=np.float64).reshape(N_FINGERS, 3)
        self.data.qpos[self.qpos_adr.ravel()] = ((t - self.home_mm) * MM).ravel()
        self.data.qvel[self.qvel_adr.ravel()] = 0.0
        self.set_targets(t)
        self._set_ctrl(t)

    def positions_mm(self) -> F64:
        """Simulated fingertip centres (4, 3), hand frame mm (from qpos: valid before mj_forward too)."""
        out: F64 = self.data.qpos[self.qpos_adr.ravel()].reshape(N_FINGERS, 3) / MM + self.home_mm
        return out

    def velocities_mm_s(self) -> F64:
        out: F64 = self.data.qvel[self.qvel_adr.ravel()].reshape(N_FINGERS, 3) / MM
        return out

    def servo_forces_n(self) -> F64:
        """The coupling force (4, 3) each tip's servos exert, N, after clipping to the limit."""
        out: F64 = self.data.actuator_force[self.act_ids.ravel()].reshape(N_FINGERS, 3).copy()
        return out

    # ---- contacts ---------------------------------------------------------------------------
    def contact_forces_n(self) -> F64:
        """Net contact force (4, 3) on each tip from everything it touches, world axes, N."""
        out: F64 = np.zeros((N_FINGERS, 3))
        d = self.data
        f6 = np.zeros(6)
        for i in range(d.ncon):
            con = d.contact[i]
            for f, gid in enumerate(self.geom_ids):
                if gid not in (con.geom1, con.geom2):
                    continue
                mujoco.mj_contactForce(self.model, d, i, f6)
                # f6 is in the contact frame (rows of con.frame; normal from geom1 to geom2), as the force
                # geom1 exerts on geom2.
                world = np.asarray(con.frame, dtype=np.float64).reshape(3, 3).T @ f6[:3]
                out[f] += world if con.geom2 == gid else -world
        return out

    def contact_normal_n(self) -> F64:
        """Total normal contact force (4,) on each tip, N."""
        out: F64 = np.zeros(N_FINGERS)
        d = self.data
        f6 = np.zeros(6)
        for i in range(d.ncon):
            con = d.contact[i]
            for f, gid in enumerate(self.geom_ids):
                if gid in (con.geom1, con.geom2):
                    mujoco.mj_contactForce(self.model, d, i, f6)
                    out[f] += f6[0]
        return out
