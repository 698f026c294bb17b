"""The simulated DeltaHand world: MuJoCo physics with the fingertips following the hand's joints.

    world = World(BlockSlide())
    world.reset(np.random.default_rng(0))
    world.set_joints(joints_mm)          # 12 travels, mm: FK gives the fingertip targets
    world.step(0.02)                     # advance the physics 20 ms
    world.task.success()

Driven by the real firmware pipeline, each step takes the virtual (or real) DeltaHand's latest
measured joints through the SDK: `world.follow(hand, dt)` reads `hand.latest(JointState)`.
"""

from __future__ import annotations

import threading
import time
from typing import Protocol

import mujoco
import numpy as np
import numpy.typing as npt

from ..hand.kinematics import N_JOINTS, HandKinematics
from ..protocol import messages as m
from .coupling import FingertipCoupling
from .model import WorldConfig, build_mjcf
from .tasks.base import Task

F64 = npt.NDArray[np.float64]


class JointSource(Protocol):
    """What `follow` needs of a hand: tilde_sdk.clients.deltahand.DeltaHand (any Device) has it."""

    def latest(self, msg_type: type[m.JointState]) -> m.JointState | None: ...


class World:
    """One hand, one table and an optional task's objects. Not thread-safe by itself: hold `lock`
    around step/reset when a camera thread renders concurrently (camera.py does)."""

    def __init__(
        self,
        task: Task | None = None,
        *,
        config: WorldConfig | None = None,
        kinematics: HandKinematics | None = None,
        seed: int | None = 0,
    ) -> None:
        self.config = config if config is not None else WorldConfig()
        self.kinematics = kinematics if kinematics is not None else HandKinematics()
        self.task = task
        self.palm_height_mm = self.config.palm_height(self.kinematics)
        self.xml = build_mjcf(
            self.kinematics,
            self.config,
            task.bodies_xml() if task is not None else "",
            task.assets_xml() if task is not None else "",
        )
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        # The near clip plane is relative to the model's extent; the legs come within a few mm of the
        # palm camera, so set it to 1 mm absolute.
        self.model.vis.map.znear = 1e-3 / self.model.stat.extent
        self.data = mujoco.MjData(self.model)
        self.coupling = FingertipCoupling(
            self.model, self.data, self.kinematics.home(), self.palm_height_mm, self.config.coupling.max_speed_mm_s
        )
        if task is not None:
            task.bind(self.model, self.data)
        self.lock = threading.RLock()
        self.joints_mm: F64 = np.zeros(N_JOINTS)
        self._tip_geoms = {int(g) for g in self.coupling.geom_ids}
        self._table_geom = int(mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "table"))
        self.reset(np.random.default_rng(seed))

    # ---- state ------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Simulated seconds since the last reset."""
        return float(self.data.time)

    def reset(self, rng: np.random.Generator | None = None, joints_mm: npt.ArrayLike | None = None) -> None:
        """Fingertips at rest on FK(joints_mm) (default: zero travel), then the task's random initial
        state from `rng`, redrawn (up to 100 times) while an object would start inside a fingertip."""
        rng = rng if rng is not None else np.random.default_rng()
        with self.lock:
            mujoco.mj_resetData(self.model, self.data)
            j = np.zeros(N_JOINTS) if joints_mm is None else np.asarray(joints_mm, dtype=np.float64)
            self.joints_mm = j.reshape(N_JOINTS).copy()
            self.coupling.place(self.kinematics.fk(self.joints_mm))
            for _ in range(100):
                if self.task is not None:
                    self.task.reset(rng)
                mujoco.mj_forward(self.model, self.data)
                if not self.tip_object_contacts():
                    return
            raise RuntimeError("World.reset: every draw put an object inside a fingertip; narrow the task's ranges")

    def tip_object_contacts(self) -> list[tuple[int, int]]:
        """(finger, geom id) of each contact between a fingertip and anything but the table."""
        out = []
        for i in range(self.data.ncon):
            c = self.data.contact[i]
            g1, g2 = int(c.geom1), int(c.geom2)
            for tip, other in ((g1, g2), (g2, g1)):
                if tip in self._tip_geoms and other != self._table_geom:
                    out.append((int(np.flatnonzero(self.coupling.geom_ids == tip)[0]), other))
        return out

    # ---- driving ------------------------------------------------------------------------
    def set_joints(self, joints_mm: npt.ArrayLike) -> None:
        """12 joint travels (mm, firmware order): the fingertip targets become their FK."""
        j = np.asarray(joints_mm, dtype=np.float64).reshape(N_JOINTS)
        tips = self.kinematics.fk(j)
        with self.lock:
            self.joints_mm = j.copy()
            self.coupling.set_targets(tips)

    def set_fingertip_targets(self, tips_mm: npt.ArrayLike) -> None:
        """Fingertip targets (4, 3) directly, hand frame mm (bypassing the joints)."""
        with self.lock:
            self.coupling.set_targets(tips_mm)

    def step(self, dt: float) -> None:
        """Advance the physics by `dt` s (rounded to whole timesteps, at least one)."""
        ts = self.model.opt.timestep
        n = max(1, round(dt / ts))
        chunk = max(1, round(self.config.coupling.slew_period_s / ts))
        with self.lock:
            while n > 0:
                if self.coupling.settled():  # the common case: one call for the whole step
                    mujoco.mj_step(self.model, self.data, nstep=n)
                    return
                k = min(chunk, n)
                self.coupling.advance(k * ts)
                mujoco.mj_step(self.model, self.data, nstep=k)
                n -= k

    def follow(self, hand: JointSource, dt: float = 0.02) -> m.JointState | None:
        """One step driven by the hand: its latest measured joints (position_um) -> FK targets, then
        step `dt`. Before the first JOINT_STATE the targets stay where they are."""
        st = hand.latest(m.JointState)
        if st is not None:
            self.set_joints(np.asarray(st.position_um, dtype=np.float64) / 1000.0)
        self.step(dt)
        return st

    def follow_for(self, hand: JointSource, duration_s: float, dt: float = 0.02, realtime: bool = True) -> int:
        """follow() for `duration_s` of simulated time, paced to the wall clock when `realtime` (the
        virtual DeltaHand runs in real time). Returns the number of steps taken."""
        steps = max(1, round(duration_s / dt))
        t0 = time.monotonic()
        for k in range(steps):
            self.follow(hand, dt)
            if realtime:
                lag = t0 + (k + 1) * dt - time.monotonic()
                if lag > 0:
                    time.sleep(lag)
        return steps

    # ---- readings ---------------------------------------------------------------------------
    def fingertips_mm(self) -> F64:
        """Simulated fingertip centres (4, 3), hand frame mm."""
        return self.coupling.positions_mm()

    def targets_mm(self) -> F64:
        """The coupling's targets (4, 3): FK of the last joints set, hand frame mm."""
        return self.coupling.targets_mm()

    def tracking_error_mm(self) -> F64:
        """|tip - target| (4,), mm."""
        out: F64 = np.linalg.norm(self.fingertips_mm() - self.targets_mm(), axis=-1)
        return out

    def success(self) -> bool:
        return self.task.success() if self.task is not None else False

    def hand_to_world_m(self, points_mm: npt.ArrayLike) -> F64:
        """Hand frame mm -> world frame m (the palm is `palm_height_mm` above the table top)."""
        p = np.asarray(points_mm, dtype=np.float64)
        out: F64 = (p + np.array([0.0, 0.0, self.palm_height_mm])) * 1e-3
        return out


__all__ = ["JointSource", "World"]
