"""The items of a run: hypothesis drives the strategies, seeded, so a seed repeats a run."""

from __future__ import annotations

import random
from typing import TYPE_CHECKING

from .kinds import EXPECT, FuzzItem
from .strategies import strategies

if TYPE_CHECKING:
    from hypothesis.strategies import SearchStrategy


def generate(n: int, seed: int, limits: list[tuple[int, int]] | None = None, batch: int = 32) -> list[FuzzItem]:
    """`n` items, every kind equally often, in a seeded random order; the same for the
    same seed. Hypothesis (generate phase only, `batch` items per example) builds each
    kind's bytes."""
    per_kind = -(-n // len(EXPECT))
    out: list[FuzzItem] = []
    for k, (kind, strat) in enumerate(sorted(strategies(limits).items())):
        got = _collect(strat, -(-per_kind // batch), batch, seed * 100 + k)
        out += [FuzzItem(kind, data) for data in got[:per_kind]]
    random.Random(seed).shuffle(out)
    return out[:n]


def _collect(strat: SearchStrategy[bytes], examples: int, batch: int, seed: int) -> list[bytes]:
    # A @given test run for its examples alone: hypothesis's generator, none of its shrinking,
    # database or health checks.
    from hypothesis import HealthCheck, Phase, given, settings
    from hypothesis import seed as hseed
    from hypothesis import strategies as st

    got: list[bytes] = []

    @hseed(seed)
    @settings(
        max_examples=examples,
        database=None,
        deadline=None,
        phases=[Phase.generate],
        suppress_health_check=list(HealthCheck),
        derandomize=False,
        print_blob=False,
    )
    @given(st.lists(strat, min_size=batch, max_size=batch))
    def collect(items: list[bytes]) -> None:
        got.extend(items)

    collect()
    return got


class ItemQueue:
    """The items a run sends: `n` generated before anything runs, then 200 more at a time,
    each batch with a seed of its own, when those run out."""

    def __init__(self, n: int, seed: int, limits: list[tuple[int, int]] | None) -> None:
        self._seed = seed
        self._limits = limits
        self._items = generate(n, seed, limits)
        self._chunk = 1

    def pop(self) -> FuzzItem:
        if not self._items:
            # (stalls the valid commands a moment)
            self._items = generate(200, self._seed * 1000 + self._chunk, self._limits)
            self._chunk += 1
        return self._items.pop(0)
