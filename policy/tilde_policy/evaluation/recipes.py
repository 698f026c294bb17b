"""Each task's configuration measured best so far (docs/results.md, "What limits the in-hand tasks"):
the expert that records the demonstrations, the frames the camera stores and the crop the encoder
sees. `make bench B=learning` and `python -m tilde_policy.evaluation --recipe` use them; the suite's
defaults (SuiteConfig) stay the main job's configuration.

    cfg = RECIPES["shape_insert"].apply(SuiteConfig())
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from tilde_policy.evaluation.suite import SuiteConfig
from tilde_sdk.world.tasks.registry import task_spec


@dataclass(frozen=True)
class Recipe:
    task: str  # the registry task: its expert records the demonstrations; the evaluation is the task's
    frames: tuple[int, int] = (48, 64)  # stored frames (h, w): DirectConfig.image_size
    crop: tuple[int, int] | None = None  # the encoder's centre crop (DemoConfig.image_size); None: the frames
    why: str = ""

    def __post_init__(self) -> None:
        task_spec(self.task)
        crop = self.crop or self.frames
        if not all(c >= 8 for c in crop) or crop[0] > self.frames[0] or crop[1] > self.frames[1]:
            raise ValueError(f"Recipe {self.task}: crop {crop} must be >= 8 px and fit in the frames {self.frames}")

    def apply(self, cfg: SuiteConfig) -> SuiteConfig:
        return replace(
            cfg,
            task=self.task,
            direct=replace(cfg.direct, image_size=self.frames),
            train=replace(cfg.train, image_size=self.crop or self.frames),
        )


RECIPES: dict[str, Recipe] = {
    "block_slide": Recipe("block_slide", why="the main job's configuration: 95 % in the suite"),
    "cap_twist": Recipe(
        "cap_twist",
        (96, 128),
        (80, 96),
        why="the best pooled Cap Twist arm: 17/40 on two seeds (2026-12-24)",
    ),
    "shape_insert": Recipe(
        "shape_insert_one_mode",
        (96, 128),
        (64, 96),
        why="the one-mode expert: 43/60 on three seeds against 19/40 from the 12-mode one (2026-12-25)",
    ),
}
