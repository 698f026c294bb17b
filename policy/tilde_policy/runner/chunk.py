"""An action chunk on the host clock: the policy's actions from its latest observation on,
one per policy step, interpolated linearly in between."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt


@dataclass(frozen=True)
class ActionChunk:
    index: int  # policy step (grid index) of its latest observation
    t0: float  # host time of that observation = the time of actions_mm[0]
    step_s: float
    actions_mm: npt.NDArray[np.float64]  # (n, 12): from the action at t0 on
    obs_time: float  # when the observation was taken (== t0)
    ready_time: float  # when inference finished

    @property
    def latency_s(self) -> float:
        return self.ready_time - self.obs_time

    @property
    def end_time(self) -> float:
        """The time of the last action; after it the chunk has nothing new to say."""
        return self.t0 + (len(self.actions_mm) - 1) * self.step_s

    def at(self, t: float) -> npt.NDArray[np.float64]:
        """The target at host time `t` (held at either end)."""
        x = (t - self.t0) / self.step_s
        n = len(self.actions_mm)
        if x <= 0 or n == 1:
            return np.array(self.actions_mm[0], dtype=np.float64)
        if x >= n - 1:
            return np.array(self.actions_mm[-1], dtype=np.float64)
        k = int(x)
        a = x - k
        return np.asarray((1.0 - a) * self.actions_mm[k] + a * self.actions_mm[k + 1], dtype=np.float64)
