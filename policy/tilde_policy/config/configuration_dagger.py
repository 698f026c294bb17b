"""DAgger session configuration: the corrections' folder and task, the teleop mode, the handover's
match, the session's and a correction's time limits, the tags and what the recorder is told."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tilde_sdk.recorder import WriterConfig
from tilde_sdk.twin import TwinMode

DAGGER_TAG = "dagger"


@dataclass(frozen=True)
class DaggerConfig:
    root: Path  # the corrections' recording folder: created, or continued (same task, boards, cameras)
    task: str = "dagger"
    mode: TwinMode = "direct"
    threshold_mm: float = 1.0  # the handover's per-joint match
    hold_s: float = 0.5  # ... held this long
    handover_timeout_s: float = 60.0  # no match by then: the policy resumes
    engage_tries: int = 3  # matches that may be lost again (a slider moved) before engage
    duration_s: float | None = None  # the session ends at the first policy step after this
    max_correction_s: float | None = None  # a longer correction is saved and given back
    tags: tuple[str, ...] = (DAGGER_TAG,)  # "dagger" is always among them
    rig: Mapping[str, Any] = field(default_factory=dict)
    calibration: Mapping[str, Any] = field(default_factory=dict)
    target_rates: Mapping[str, float] = field(default_factory=dict)  # overrides by stream name
    min_rate_fraction: float | None = 0.84
    writer: WriterConfig = field(default_factory=WriterConfig)
    poll_interval_s: float = 0.01
    status_interval_s: float = 0.1

    def __post_init__(self) -> None:
        if self.mode not in ("direct", "relay"):
            raise ValueError(f"mode must be 'direct' or 'relay', got {self.mode!r}")
        if not self.task:
            raise ValueError("a task description is required")
        if self.threshold_mm <= 0 or self.hold_s < 0 or self.handover_timeout_s <= 0 or self.engage_tries < 1:
            raise ValueError("need threshold_mm > 0, hold_s >= 0, handover_timeout_s > 0 and engage_tries >= 1")
        for name in ("duration_s", "max_correction_s"):
            v = getattr(self, name)
            if v is not None and v <= 0:
                raise ValueError(f"{name} must be None or > 0, got {v}")
        tags: Any = self.tags  # a lone str would pass as its letters
        if isinstance(tags, str):
            raise ValueError(f"tags must be a sequence of strings, got {tags!r}")
        object.__setattr__(self, "root", Path(self.root))
        object.__setattr__(self, "tags", tuple(dict.fromkeys((DAGGER_TAG, *tags))))
