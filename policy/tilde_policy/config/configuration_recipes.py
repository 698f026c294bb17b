"""Each task's configuration measured best so far (docs/results.md, "What limits the in-hand tasks"):
the registry task whose expert records the demonstrations, the frames the camera stores, the crop the
encoder sees, the scene reader its backbone starts from (tilde_policy.reader) and, for the main job
through the rig, the episodes' lengths. `make demo TASK=...`,
`make bench B=learning` and `python -m tilde_policy.evaluation --recipe` use them; DemoConfig's and
the suite's defaults stay the main job's Block Slide configuration.

    cfg = RECIPES["shape_insert"].demo_config(DemoConfig())
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from tilde_policy.config.configuration_pipeline import DemoConfig
from tilde_policy.config.configuration_reader import ReaderConfig
from tilde_sdk.world.tasks.registry import task_spec


@dataclass(frozen=True)
class Recipe:
    task: str  # the registry task: its expert records the demonstrations; the evaluation is the task's
    frames: tuple[int, int] = (48, 64)  # stored frames (h, w)
    crop: tuple[int, int] | None = None  # the encoder's centre crop; None: the whole frame
    # The main job's episodes through the rig (None: DemoConfig's); the suite uses the task's own.
    episode_time_s: float | None = None
    eval_time_s: float | None = None
    reader: ReaderConfig | None = None  # the camera's backbone from a scene reader (tilde_policy.reader)
    why: str = ""

    def __post_init__(self) -> None:
        task_spec(self.task)
        crop = self.image_size
        if min(crop) < 8 or crop[0] > self.frames[0] or crop[1] > self.frames[1]:
            raise ValueError(f"Recipe {self.task}: crop {crop} must be >= 8 px and fit in the frames {self.frames}")

    @property
    def image_size(self) -> tuple[int, int]:
        """What the encoder sees (DemoConfig.image_size)."""
        return self.crop or self.frames

    def training(self, base: DemoConfig) -> DemoConfig:
        """`base` with the recipe's task, frames, crop and reader: what the suite trains (it keeps the
        task's own episode lengths)."""
        return replace(base, task=self.task, image_size=self.image_size, frame_size=self.frames, reader=self.reader)

    def demo_config(self, base: DemoConfig) -> DemoConfig:
        """`training(base)` with the main job's episode lengths through the rig."""
        cfg = self.training(base)
        if self.episode_time_s is not None:
            cfg = replace(cfg, episode_time_s=self.episode_time_s)
        return cfg if self.eval_time_s is None else replace(cfg, eval_time_s=self.eval_time_s)


RECIPES: dict[str, Recipe] = {
    "block_slide": Recipe("block_slide", why="the main job's configuration: 95 % in the suite"),
    "cap_twist": Recipe(
        "cap_twist",
        (96, 128),
        (80, 96),
        episode_time_s=6.0,
        eval_time_s=10.0,
        reader=ReaderConfig(),
        why="a scene reader's frozen backbone: from the demonstrations alone the encoder did not read the "
        "target (17/40 on two seeds, 2026-12-24); from 20 000 rendered scenes it does (2026-12-25)",
    ),
    "shape_insert": Recipe(
        "shape_insert_one_mode",
        (96, 128),
        (64, 96),
        episode_time_s=9.0,
        eval_time_s=12.0,
        why="the one-mode expert: 43/60 on three seeds against 19/40 from the 12-mode one (2026-12-25)",
    ),
}
