"""What the main job measured: one closed-loop evaluation episode, and the whole run's artefacts,
figures and stage times."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class EvalEpisode:
    seed: int
    success: bool
    first_success_s: float | None  # first time the task's check passed within the episode
    done_s: float | None  # when the episode ended done (the task solved, hand home, held), or None
    error: float  # the task's error figure at the end (TaskSpec.error_key: Block Slide's block to goal, mm)
    stop_reason: str
    best_error: float = float("nan")  # the smallest it was within the episode
    world_realtime: float = float("nan")  # simulated s per wall s (below 1: the world fell behind)
    latency_ms_p95: float = float("nan")  # the runner's observation-to-chunk latency


def success_rate(episodes: Sequence[EvalEpisode]) -> float:
    return sum(e.success for e in episodes) / max(1, len(episodes))


@dataclass
class DemoResult:
    out: Path
    recorded: list[Path] = field(default_factory=list)
    dataset: Path | None = None
    dataset_steps: int = 0
    checkpoint: Path | None = None
    final_loss: float = float("nan")
    evaluation: list[EvalEpisode] = field(default_factory=list)
    expert_success: list[bool] = field(default_factory=list)
    video: Path | None = None
    plot: Path | None = None
    mapping_error_mm: list[float] = field(default_factory=list)  # per plotted demonstration
    times_s: dict[str, float] = field(default_factory=dict)

    @property
    def success_rate(self) -> float:
        return success_rate(self.evaluation)
