"""The world's tasks as gymnasium envs, in LeRobot's conventions (as gym_pusht's and gym_aloha's):

    observation  {"agent_pos": (12,) float32 joints, mm, in lerobot_robot_tilde's joint order,
                  "pixels": {<camera_name>: (H, W, 3) uint8 in-hand view}}   (obs_type "pixels_agent_pos")
                 {"agent_pos": ...}                                          (obs_type "agent_pos")
    action       (12,) joint targets, mm, clipped to the stock board's limits (1..19 mm) as its firmware does
    reward       1.0 on the step the task's check holds, else 0.0; the episode terminates there
    info         {"is_success": bool, **the task's info() figures}

No board: each joint moves toward its target at `joint_speed_mm_s` (28 mm/s, the virtual DeltaHand's
measured slew, as tilde_policy's board-less evaluation), stepped `control_hz` times a second, and the
world's physics follows; time is the world's own, so an episode runs faster than real time.
Episodes start at the task's rest pose with the task's own random reset (seeded by reset(seed)).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium import spaces

from lerobot_robot_tilde.joints import N_JOINTS
from tilde_sdk.hand.limits import DEFAULT_LIMITS_MM, STROKE_MM
from tilde_sdk.world import InHandCamera, World
from tilde_sdk.world.tasks.registry import task_spec

F64 = npt.NDArray[np.float64]
U8 = npt.NDArray[np.uint8]
OBS_TYPES = ("pixels_agent_pos", "agent_pos")
DESCRIPTIONS = {
    "block_slide": "Slide the block into the green goal",
    "cap_twist": "Turn the cap until its stripe points at the green tick",
    "shape_insert": "Put the flower-shaped block into its hole",
}


class TildeWorldEnv(gym.Env[dict[str, Any], npt.NDArray[np.float32]]):  # type: ignore[misc]  # untyped here
    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 20}  # noqa: RUF012  # set per instance

    def __init__(
        self,
        task: str = "block_slide",
        obs_type: str = "pixels_agent_pos",
        camera_name: str = "in_hand",
        observation_height: int = 240,
        observation_width: int = 320,
        fps: int = 20,
        control_hz: float = 40.0,
        joint_speed_mm_s: float = 28.0,
        render_mode: str | None = "rgb_array",
    ) -> None:
        if obs_type not in OBS_TYPES:
            raise ValueError(f"obs_type must be one of {OBS_TYPES}, got {obs_type!r}")
        if fps <= 0 or control_hz < fps or joint_speed_mm_s <= 0:
            raise ValueError("fps must be > 0, control_hz >= fps, joint_speed_mm_s > 0")
        spec = task_spec(task)
        self.task = task
        self.task_description = DESCRIPTIONS.get(task, task)
        self.obs_type, self.camera_name = obs_type, camera_name
        self.size = (observation_height, observation_width)
        self.fps = fps
        self.metadata = {**self.metadata, "render_fps": fps}
        self.render_mode = render_mode
        self.substeps = max(1, round(control_hz / fps))
        self.speed = joint_speed_mm_s
        self.lo, self.hi = DEFAULT_LIMITS_MM
        self.world = World(spec.task(None))
        self.rest: F64 = np.clip(spec.rest(), self.lo, self.hi)
        self.joints: F64 = self.rest.copy()
        self._camera: InHandCamera | None = None
        self.action_space = spaces.Box(self.lo, self.hi, shape=(N_JOINTS,), dtype=np.float32)
        state = spaces.Box(0.0, STROKE_MM, shape=(N_JOINTS,), dtype=np.float32)
        obs: dict[str, spaces.Space[Any]] = {"agent_pos": state}
        if obs_type == "pixels_agent_pos":
            image = spaces.Box(0, 255, shape=(*self.size, 3), dtype=np.uint8)
            obs["pixels"] = spaces.Dict({camera_name: image})
        self.observation_space = spaces.Dict(obs)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        super().reset(seed=seed)
        self.joints = self.rest.copy()
        self.world.reset(self.np_random, joints_mm=self.joints)
        self.world.set_joints(self.joints)
        return self._observation(), {"is_success": False}

    def step(self, action: npt.ArrayLike) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        target = np.clip(np.asarray(action, dtype=np.float64).reshape(N_JOINTS), self.lo, self.hi)
        dt = 1.0 / (self.fps * self.substeps)
        lim = self.speed * dt
        for _ in range(self.substeps):
            self.joints = self.joints + np.clip(target - self.joints, -lim, lim)
            self.world.set_joints(self.joints)
            self.world.step(dt)
        success = bool(self.world.success())
        info: dict[str, Any] = {"is_success": success}
        if self.world.task is not None:
            info.update(self.world.task.info())
        return self._observation(), float(success), success, False, info

    def render(self) -> U8:  # rgb_array only
        return self._render()

    def close(self) -> None:
        if self._camera is not None:
            self._camera.close()
            self._camera = None

    def _render(self) -> U8:
        if self._camera is None:  # made on first use: its GL context belongs to this thread
            self._camera = InHandCamera(self.world, self.size)
        return self._camera.render()

    def _observation(self) -> dict[str, Any]:
        obs: dict[str, Any] = {"agent_pos": self.joints.astype(np.float32)}
        if self.obs_type == "pixels_agent_pos":
            obs["pixels"] = {self.camera_name: self._render()}
        return obs
