"""A DeltaHand under test, real or virtual (shared by hil/ and bench/)."""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable, Iterator
from typing import TypeVar

import pytest

from tilde_sdk.sim.deltahand_sim import VirtualDeltaHand

T = TypeVar("T")


class DeltaHandRig:
    """A DeltaHand under test. The virtual one runs in lockstep: simulated time moves
    only when a test says so (`run_us`), or while a request waits for its answer
    (`call`), so every figure is deterministic and independent of the machine's load."""

    def __init__(self, sim: VirtualDeltaHand | None, port: str) -> None:
        self.sim = sim
        self.port = port

    def need_sim(self) -> VirtualDeltaHand:
        if self.sim is None:
            pytest.skip("drives the plant model: needs the virtual DeltaHand (run without --deltahand-port)")
        return self.sim

    def run_us(self, us: int) -> None:
        if self.sim is None:
            time.sleep(us / 1e6)
        else:
            self.sim.run_us(us)

    @contextlib.contextmanager
    def pumping(self, step_us: int = 200) -> Iterator[None]:
        """Advances simulated time in small steps while the block runs (requests wait for answers)."""
        if self.sim is None:
            yield
            return
        sim = self.sim
        stop = threading.Event()

        def pump() -> None:
            while not stop.is_set():
                sim.run_us(step_us)

        t = threading.Thread(target=pump, name="deltahand-pump", daemon=True)
        t.start()
        try:
            yield
        finally:
            stop.set()
            t.join(timeout=10.0)

    def call(self, fn: Callable[..., T], *args: object, **kwargs: object) -> T:
        with self.pumping():
            return fn(*args, **kwargs)
