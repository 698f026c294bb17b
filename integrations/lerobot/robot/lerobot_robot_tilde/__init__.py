"""The Tilde DeltaHand as a LeRobot robot: `--robot.type=tilde_deltahand` (docs/lerobot.md).

LeRobot imports this package on start (an installed distribution named lerobot_robot_*), which
registers the config; LeRobot then finds TildeDeltaHand here by the config's name.
"""

from .config_tilde_deltahand import TildeDeltaHandConfig
from .joints import JOINT_NAMES, N_JOINTS
from .tilde_deltahand import TildeDeltaHand

__all__ = ["JOINT_NAMES", "N_JOINTS", "TildeDeltaHand", "TildeDeltaHandConfig"]
