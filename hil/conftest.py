"""Integration tests against the boards: real ones when their ports are given,
the virtual ones (the real firmware images, simulated) otherwise.

    pytest hil                                   # virtual TeleHand (simavr)
    pytest hil --telehand-port /dev/serial/by-id/usb-Arduino...   # a real Mega

Tests that must move the sliders themselves need the virtual board (on real
hardware nothing can set a pin voltage); they say so when skipped.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from tilde_sdk.link.device import Device
from tilde_sdk.sim.deltahand_sim import VirtualDeltaHand
from tilde_sdk.sim.telehand_sim import VirtualTeleHand

from .deltahand_rig import DeltaHandRig


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--telehand-port", default=None, help="a real TeleHand's serial port (else: the virtual one)")
    parser.addoption("--deltahand-port", default=None, help="a real DeltaHand's serial port (else: the virtual one)")


class TeleHandRig:
    """A TeleHand under test: the device link and, when virtual, the simulator."""

    def __init__(self, sim: VirtualTeleHand | None, port: str) -> None:
        self.sim = sim
        self.port = port

    def need_sim(self) -> VirtualTeleHand:
        if self.sim is None:
            pytest.skip("drives pin voltages: needs the virtual TeleHand (run without --telehand-port)")
        return self.sim

    def sim_time_us(self) -> int:
        return self.need_sim().time_us()

    def wait_sim_us(self, us: int, timeout_s: float = 30.0) -> None:
        """Waits until `us` of simulated time have passed (the simulator runs in fast mode)."""
        if self.sim is None:
            time.sleep(us / 1e6)
            return
        end = self.sim.time_us() + us
        deadline = time.monotonic() + timeout_s
        while self.sim.time_us() < end:
            if time.monotonic() > deadline:
                raise TimeoutError(f"simulated time did not advance {us} us in {timeout_s} s")
            time.sleep(0.005)


@pytest.fixture
def telehand(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[TeleHandRig]:
    port = request.config.getoption("--telehand-port")
    if port:
        yield TeleHandRig(None, port)
        return
    with VirtualTeleHand(mode="fast", eeprom=tmp_path / "eeprom.bin") as sim:
        yield TeleHandRig(sim, sim.uart0)


@pytest.fixture
def telehand_device(telehand: TeleHandRig) -> Iterator[Device]:
    with Device(telehand.port, timeout=2.0) as dev:
        yield dev


@pytest.fixture
def deltahand(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[DeltaHandRig]:
    port = request.config.getoption("--deltahand-port")
    if port:
        yield DeltaHandRig(None, port)
        return
    with VirtualDeltaHand(mode="lockstep", storage=tmp_path / "flash.bin", seed=1) as sim:
        yield DeltaHandRig(sim, sim.host)


@pytest.fixture
def deltahand_device(deltahand: DeltaHandRig) -> Iterator[Device]:
    with Device(deltahand.port, timeout=2.0, handshake=False) as dev:
        deltahand.call(dev.hello)
        yield dev


@pytest.fixture(autouse=True)
def _config_copies(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> None:
    """Configuration copies (written on every CONFIG_STORE SAVE) go to a temporary folder, not ~/.config."""
    monkeypatch.setenv("TILDE_CONFIG_DIR", str(tmp_path_factory.mktemp("config-copies")))
