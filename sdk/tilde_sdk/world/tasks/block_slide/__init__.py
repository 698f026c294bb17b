"""Block Slide: push a block across the table into a goal disc (task.py), and its scripted expert
(expert.py)."""

from .expert import COMFORT_MARGIN_MM, BlockSlideExpert, BlockSlideExpertConfig, PushMode
from .task import DEMO_NEAR_START_P, BlockSlide

__all__ = [
    "COMFORT_MARGIN_MM",
    "DEMO_NEAR_START_P",
    "BlockSlide",
    "BlockSlideExpert",
    "BlockSlideExpertConfig",
    "PushMode",
]
