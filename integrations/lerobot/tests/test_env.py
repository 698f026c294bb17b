"""The world's tasks as LeRobot envs: made by LeRobot's own factory from `--env.type=tilde`, with the
observation keys, features and success flag lerobot-eval reads."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from lerobot.envs.factory import make_env, make_env_config
from lerobot.envs.utils import env_to_policy_features, preprocess_observation
from lerobot.utils.import_utils import register_third_party_plugins

from lerobot_env_tilde.env import TildeWorldEnv
from lerobot_robot_tilde import N_JOINTS

pytest_plugins = ["plugin_support"]  # the shared fixtures (private_env, rig)


@pytest.fixture(scope="module")
def plugins(private_env: Path) -> None:
    register_third_party_plugins()


def test_lerobot_makes_the_env_from_its_config(plugins: None) -> None:
    cfg = make_env_config("tilde", task="block_slide", observation_height=48, observation_width=64)
    feats = env_to_policy_features(cfg)
    assert feats["observation.state"].shape == (N_JOINTS,)
    assert feats["observation.images.in_hand"].shape == (3, 48, 64)
    assert feats["action"].shape == (N_JOINTS,)
    envs = make_env(cfg, n_envs=1)
    vec = envs["tilde"][0]
    try:
        obs, _ = vec.reset(seed=[3])
        batch = preprocess_observation(obs)  # what lerobot-eval hands the policy
        assert tuple(batch["observation.state"].shape) == (1, N_JOINTS)
        assert tuple(batch["observation.images.in_hand"].shape) == (1, 3, 48, 64)
        assert vec.call("_max_episode_steps")[0] == cfg.episode_length
        assert vec.call("task_description")[0] == "Slide the block into the green goal"
        _, reward, terminated, truncated, info = vec.step(np.full((1, N_JOINTS), 10.0, dtype=np.float32))
        assert "is_success" in info and not info["is_success"][0]
        assert reward[0] == 0.0 and not terminated[0] and not truncated[0]
    finally:
        vec.close()


def test_actions_move_the_joints_at_the_actuators_speed_within_the_limits() -> None:
    env = TildeWorldEnv(observation_height=48, observation_width=64, fps=10)
    obs, _ = env.reset(seed=0)
    start = obs["agent_pos"].copy()
    target = np.full(N_JOINTS, 30.0)  # beyond the board's 19 mm: clipped as the firmware clips
    obs, *_ = env.step(target)
    np.testing.assert_allclose(obs["agent_pos"], np.minimum(start + 2.8, 19.0), atol=1e-4)  # 28 mm/s for 0.1 s
    for _ in range(20):
        obs, *_ = env.step(target)
    np.testing.assert_allclose(obs["agent_pos"], 19.0, atol=1e-4)
    assert obs["pixels"]["in_hand"].shape == (48, 64, 3) and obs["pixels"]["in_hand"].dtype == np.uint8
    env.close()


def test_success_when_the_block_is_in_the_goal() -> None:
    env = TildeWorldEnv(obs_type="agent_pos")
    env.reset(seed=1)
    _, reward, terminated, _, info = env.step(env.joints)
    assert not info["is_success"] and info["distance_mm"] > 4.0
    task = env.world.task
    task.place_block(task.goal_mm)  # type: ignore[union-attr]
    _, reward, terminated, _, info = env.step(env.joints)
    assert info["is_success"] and terminated and reward == 1.0
    assert info["distance_mm"] < 1.0
    env.close()


def test_same_seed_same_scene() -> None:
    a, b = TildeWorldEnv(obs_type="agent_pos"), TildeWorldEnv(obs_type="agent_pos")
    a.reset(seed=7)
    b.reset(seed=7)
    _, _, _, _, ia = a.step(a.joints)
    _, _, _, _, ib = b.step(b.joints)
    assert ia["distance_mm"] == ib["distance_mm"]
