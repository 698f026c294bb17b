"""Shape Insert: drop a flower-shaped block (flower.py) into its hole in a board (task.py), and the
scripted expert that pinches, turns and places it (expert.py: settings and phases; planning.py: its
geometry and plan)."""

from .expert import ShapeInsertExpert, ShapeInsertExpertConfig
from .flower import FlowerSpec
from .planning import CARRIER, PLACERS, TurnPlan
from .task import ShapeInsert

__all__ = [
    "CARRIER",
    "PLACERS",
    "FlowerSpec",
    "ShapeInsert",
    "ShapeInsertExpert",
    "ShapeInsertExpertConfig",
    "TurnPlan",
]
