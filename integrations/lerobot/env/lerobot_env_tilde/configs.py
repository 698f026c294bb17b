"""`--env.type=tilde`: the world's tasks as LeRobot's EnvConfig, with the features LeRobot's policies
and lerobot-eval read (the names a recording from lerobot_robot_tilde has)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_IMAGES, OBS_STATE

from lerobot_robot_tilde.joints import N_JOINTS

PACKAGE = "lerobot_env_tilde"


def _action_features() -> dict[str, Any]:
    return {ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(N_JOINTS,))}


@EnvConfig.register_subclass("tilde")
@dataclass
class TildeEnv(EnvConfig):  # type: ignore[misc]  # LeRobot is untyped here (mypy override)
    task: str | None = "block_slide"  # block_slide, cap_twist or shape_insert
    fps: int = 20
    episode_length: int = 200  # steps: 10 s at 20 fps
    obs_type: str = "pixels_agent_pos"  # or agent_pos (no camera)
    camera_name: str = "in_hand"  # the robot's --robot.camera_name, so a recording's features match
    observation_height: int = 240
    observation_width: int = 320
    render_mode: str = "rgb_array"
    features: dict[str, Any] = field(default_factory=_action_features)
    features_map: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.features["agent_pos"] = PolicyFeature(type=FeatureType.STATE, shape=(N_JOINTS,))
        self.features_map.update({ACTION: ACTION, "agent_pos": OBS_STATE})
        if self.obs_type == "pixels_agent_pos":
            key = f"pixels/{self.camera_name}"
            shape = (self.observation_height, self.observation_width, 3)
            self.features[key] = PolicyFeature(type=FeatureType.VISUAL, shape=shape)
            self.features_map[key] = f"{OBS_IMAGES}.{self.camera_name}"

    @property
    def package_name(self) -> str:
        return PACKAGE  # imported when the gym id is not registered yet

    @property
    def gym_kwargs(self) -> dict[str, Any]:
        return {
            "obs_type": self.obs_type,
            "camera_name": self.camera_name,
            "observation_height": self.observation_height,
            "observation_width": self.observation_width,
            "fps": self.fps,
            "render_mode": self.render_mode,
            "max_episode_steps": self.episode_length,
        }
