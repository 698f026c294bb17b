"""Cap Twist: turn a cap on its hinge by a target angle (task.py), and its scripted expert (expert.py)."""

from .expert import MODES, CapTwistExpert, CapTwistExpertConfig
from .task import CapTwist

__all__ = ["MODES", "CapTwist", "CapTwistExpert", "CapTwistExpertConfig"]
