"""The hand and the world around it: the world following the DeltaHand's measured joints in its own
thread, the virtual rig (or the DeltaHand alone) with that world and its in-hand camera, and the
waits on the measured joints that the recording and the evaluation share."""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import numpy.typing as npt

from tilde_policy.config.configuration_pipeline import CAMERA
from tilde_sdk.camera import Camera
from tilde_sdk.clients.deltahand import DeltaHand
from tilde_sdk.clients.telehand import TeleHand
from tilde_sdk.protocol import messages as m
from tilde_sdk.sim import VirtualDeltaHand
from tilde_sdk.sim.rig import VirtualRig
from tilde_sdk.world import World, hand_camera

F64 = npt.NDArray[np.float64]


class HeldFor:
    """Whether a condition has held without a break for `hold_s` on the caller's clock: when an
    episode is done (a demonstration's expert home, an evaluation's block in the goal with the hand
    home), not a moment's pass of the check on the way through. `hold_s` None: it never holds."""

    def __init__(self, hold_s: float | None) -> None:
        self.hold_s = hold_s if hold_s is not None else math.inf
        self._since: float | None = None

    def reset(self) -> None:
        self._since = None

    def update(self, ok: bool, now: float) -> bool:
        if not ok:
            self._since = None
            return False
        if self._since is None:
            self._since = now
        return now - self._since >= self.hold_s


class WorldFollower:
    """The world following the hand's measured joints in its own thread, paced to the wall clock.
    `on_step` (optional) runs after every step, under the world's lock (success checks)."""

    def __init__(self, world: World, hand: DeltaHand, rate_hz: float = 50.0) -> None:
        self.world, self.hand, self.dt = world, hand, 1.0 / rate_hz
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="world-follow", daemon=True)
        self.on_step: Callable[[], None] | None = None
        self.error: BaseException | None = None

    def __enter__(self) -> WorldFollower:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(2.0)

    def _run(self) -> None:
        next_t = time.monotonic()
        try:
            while not self._stop.is_set():
                with self.world.lock:
                    self.world.follow(self.hand, self.dt)
                    if self.on_step is not None:
                        self.on_step()
                next_t += self.dt
                lag = next_t - time.monotonic()
                if lag > 0:
                    time.sleep(lag)
                else:  # behind (a loaded machine): do not try to catch up in a burst
                    next_t = time.monotonic()
        except BaseException as exc:  # surface to the main thread rather than die silently
            self.error = exc


@contextmanager
def rig_and_world(
    workdir: Path, world: World
) -> Iterator[tuple[VirtualRig, TeleHand, DeltaHand, WorldFollower, Camera]]:
    """The virtual rig with the world following its DeltaHand and the world's in-hand camera."""
    with (
        VirtualRig(workdir=workdir) as rig,
        TeleHand(rig.telehand_port) as tele,
        DeltaHand(rig.deltahand_port) as hand,
        WorldFollower(world, hand) as follower,
        hand_camera(world, name=CAMERA) as cam,
    ):
        cam.wait_first(10.0)
        yield rig, tele, hand, follower, cam


@contextmanager
def hand_and_world(workdir: Path, world: World) -> Iterator[tuple[DeltaHand, WorldFollower, Camera]]:
    """The virtual DeltaHand alone with the world following it and the world's in-hand camera: the
    policy drives the hand, so no TeleHand runs (its simulator would take most of a core from the
    policy's inference)."""
    workdir.mkdir(parents=True, exist_ok=True)
    with (
        VirtualDeltaHand(
            mode="realtime", storage=workdir / "deltahand.flash", log=workdir / "deltahand_sim.log"
        ) as sim,
        DeltaHand(sim.host) as hand,
        WorldFollower(world, hand) as follower,
        hand_camera(world, name=CAMERA) as cam,
    ):
        cam.wait_first(10.0)
        yield hand, follower, cam


def wait_until(ok: Callable[[], bool], timeout_s: float) -> bool:
    t_end = time.monotonic() + timeout_s
    while not ok():
        if time.monotonic() >= t_end:
            return False
        time.sleep(0.02)
    return True


def measured(hand: DeltaHand, default: F64) -> F64:
    """The newest measured joints (mm), or `default` before the first JOINT_STATE."""
    st = hand.latest(m.JointState)
    return default if st is None else np.asarray(st.position_um, dtype=np.float64) / 1000.0


def at(hand: DeltaHand, joints: F64, tol_mm: float) -> bool:
    """Every measured joint within `tol_mm` of `joints` (never before the first JOINT_STATE)."""
    return float(np.max(np.abs(measured(hand, joints + 100.0) - joints))) <= tol_mm


def move_to_rest(hand: DeltaHand, rest: F64, timeout_s: float = 3.0, tol_mm: float = 0.3) -> None:
    """POSITION-mode targets to the rest pose; returns once the measured joints are there."""
    hand.set_targets(rest)
    wait_until(lambda: at(hand, rest, tol_mm), timeout_s)
