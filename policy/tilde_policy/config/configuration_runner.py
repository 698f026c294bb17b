"""Runner configuration: control rate, staleness thresholds, inference settings."""

from __future__ import annotations

import math
from dataclasses import dataclass

from tilde_policy.threads import check_cpu_threads


def _positive(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise ValueError(f"RunnerConfig.{name} must be a finite number > 0, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class RunnerConfig:
    """What `tilde_policy.runner.PolicyRunner` runs with.

    control_hz: targets are sent at this rate, interpolated between the chunk's steps.
    max_state_age_s / max_frame_age_s: an observation older than this stops the hand (it
        then holds its measured pose), so a frozen camera or a dead link never drives it.
    max_stall_s: the chunk ran out (inference too slow or stuck) for this long: stop.
    lead_steps: the next chunk is asked for this many policy steps before the current one's
        execution window ends; None sizes it from the measured inference latency.
    num_inference_steps: DDIM steps for a diffusion policy (None: its config's).
    first_chunk_timeout_s: the first inference, which also warms the model up.
    log_path: a JSON-lines log of chunks, stalls and the stop (None: no file).
    cpu_threads: torch's CPU threads: None keeps its setting, a number fixes it, "auto" follows
        the cores other work leaves free (tilde_policy.threads), re-checked every 10 s.
    """

    control_hz: float = 50.0
    max_state_age_s: float = 0.25  # a 2-core host running inference can delay the reader ~100 ms
    max_frame_age_s: float = 0.5
    max_stall_s: float = 1.0
    lead_steps: int | None = None
    num_inference_steps: int | None = None
    device: str = "cpu"
    seed: int = 0
    first_chunk_timeout_s: float = 60.0
    log_path: str | None = None
    cpu_threads: int | str | None = None

    def __post_init__(self) -> None:
        check_cpu_threads(self.cpu_threads)
        for name in ("control_hz", "max_state_age_s", "max_frame_age_s", "max_stall_s", "first_chunk_timeout_s"):
            _positive(name, getattr(self, name))
        if self.control_hz > 1000:
            raise ValueError(
                f"RunnerConfig.control_hz must be <= 1000 (the board's control rate), got {self.control_hz}"
            )
        if self.lead_steps is not None and (
            isinstance(self.lead_steps, bool) or not isinstance(self.lead_steps, int) or self.lead_steps < 0
        ):
            raise ValueError(f"RunnerConfig.lead_steps must be None or an int >= 0, got {self.lead_steps!r}")
        n = self.num_inference_steps
        if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 1):
            raise ValueError(f"RunnerConfig.num_inference_steps must be None or an int >= 1, got {n!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"RunnerConfig.seed must be an int >= 0, got {self.seed!r}")
        if not isinstance(self.device, str) or not self.device:
            raise ValueError(f"RunnerConfig.device must be a device name, got {self.device!r}")
