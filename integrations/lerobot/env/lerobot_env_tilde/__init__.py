"""The Tilde MuJoCo world as LeRobot envs: `--env.type=tilde --env.task=block_slide` (docs/lerobot.md).

LeRobot imports this package on start (an installed distribution named lerobot_env_*): it registers
the EnvConfig and one gymnasium id per task, `lerobot_env_tilde/<task>`.
"""

import gymnasium as gym

from tilde_sdk.world.tasks.registry import TASK_SPECS

from .configs import PACKAGE, TildeEnv

for _task in TASK_SPECS:
    if f"{PACKAGE}/{_task}" not in gym.registry:
        gym.register(id=f"{PACKAGE}/{_task}", entry_point=f"{PACKAGE}.env:TildeWorldEnv", kwargs={"task": _task})

__all__ = ["TildeEnv"]
