"""The Tilde TeleHand as a LeRobot teleoperator: `--teleop.type=tilde_telehand` (docs/lerobot.md).

LeRobot imports this package on start (an installed distribution named lerobot_teleoperator_*),
which registers the config; LeRobot then finds TildeTeleHand here by the config's name.
"""

from .config_tilde_telehand import TildeTeleHandConfig
from .tilde_telehand import TildeTeleHand

__all__ = ["TildeTeleHand", "TildeTeleHandConfig"]
