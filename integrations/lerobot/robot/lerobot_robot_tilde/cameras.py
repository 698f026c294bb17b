"""The robot's in-hand camera, from one spec string, through the SDK's camera sources.

world[:<task>]     the MuJoCo world's rendered in-hand camera (tilde_sdk.world), the world
                   following the DeltaHand's measured joints in a thread at 50 Hz (needs
                   tilde_sdk[world]); task block_slide (default), cap_twist or shape_insert
fingertips         the virtual rig's stand-in: the fingertips drawn from FK (tilde_sdk.sim)
anything else      tilde_sdk.camera.open_camera: a device index or /dev/videoN, an http/rtsp
                   URL (the hand's Raspberry Pi stream), a video file, synthetic[:bars|checker|noise]
"""

from __future__ import annotations

import logging
import threading
import time
from contextlib import suppress
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from tilde_sdk.camera import Camera, SyntheticCamera, open_camera
from tilde_sdk.clients.deltahand import DeltaHand

if TYPE_CHECKING:
    from tilde_sdk.world import World

log = logging.getLogger(__name__)

WORLD_HZ = 50.0  # the world's control step, as the main job's WorldFollower


class WorldFollower:
    """The world stepping after the hand's measured joints, paced to the wall clock."""

    def __init__(self, world: World, hand: DeltaHand, rate_hz: float = WORLD_HZ) -> None:
        self.world, self.hand, self.dt = world, hand, 1.0 / rate_hz
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="tilde-world-follow", daemon=True)
        self.error: BaseException | None = None

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2.0)

    def _run(self) -> None:
        next_t = time.monotonic()
        try:
            while not self._stop.is_set():
                self.world.follow(self.hand, self.dt)
                next_t += self.dt
                lag = next_t - time.monotonic()
                if lag > 0:
                    self._stop.wait(lag)
                else:  # behind on a loaded machine: carry on, no burst to catch up
                    next_t = time.monotonic()
        except BaseException as exc:  # kept for the robot to report; the thread ends
            self.error = exc
            log.exception("the world stopped following the hand")


@dataclass
class InHandCamera:
    """A started SDK camera, and the world behind it when it is the world's."""

    camera: Camera
    world: World | None = None
    follower: WorldFollower | None = None

    def close(self) -> None:
        if self.follower is not None:
            self.follower.stop()
        with suppress(Exception):
            self.camera.stop()


def world_task(spec: str) -> str | None:
    """The world task a `world[:<task>]` spec names, or None for other specs."""
    kind, _, task = spec.partition(":")
    return (task or "block_slide") if kind == "world" else None


def open_in_hand(
    spec: str, hand: DeltaHand, *, name: str, size: tuple[int, int], fps: float, world_seed: int | None = 0
) -> InHandCamera:
    """The camera `spec` names (see the module doc), started, with its first frame in."""
    task = world_task(spec)
    if task is not None:
        from tilde_sdk.world import World, render_callable
        from tilde_sdk.world.tasks.registry import task_spec

        world = World(task_spec(task).task(None), seed=world_seed)
        # The scene starts where the hand is, not at zero travel, so nothing is flung at the first step.
        world.reset(np.random.default_rng(world_seed), joints_mm=hand.positions_mm())
        follower = WorldFollower(world, hand)
        follower.start()
        cam: Camera = SyntheticCamera(render_callable(world, size), name=name, fps=fps)
        out = InHandCamera(cam, world, follower)
    elif spec == "fingertips":
        from tilde_sdk.sim.hand_camera import hand_camera

        out = InHandCamera(hand_camera(hand, fps=fps, size=size, name=name))
    else:
        out = InHandCamera(open_camera(spec, name=name, fps=fps, size=size))
    try:
        out.camera.start()
        out.camera.wait_first(10.0)
    except BaseException:
        out.close()
        raise
    return out
