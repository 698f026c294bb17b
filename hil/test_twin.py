"""Twin mode end to end, no PC in the loop: the real TeleHand image in simavr with its
UART1 wired to the virtual DeltaHand's Serial1. Sliders moved by the test must be
followed by the DeltaHand's joints. Both boards run in real time, as on a bench."""

from __future__ import annotations

import time
from pathlib import Path

from tilde_sdk.link.device import Device
from tilde_sdk.protocol import messages as m
from tilde_sdk.sim.deltahand_sim import VirtualDeltaHand
from tilde_sdk.sim.telehand_sim import VirtualTeleHand

_MAP = m.PARAMS[int(m.ParamId.CAL_JOINT_MAP)].default
assert isinstance(_MAP, tuple)
JOINT_OF_SLIDER: tuple[int, ...] = _MAP


def wait_positions(dev: Device, expected: list[float], tol_um: float, timeout_s: float) -> m.JointState:
    deadline = time.monotonic() + timeout_s
    last: m.JointState | None = None
    while time.monotonic() < deadline:
        last = dev.wait_for(m.JointState, timeout=1.0)
        if all(abs(p - e) <= tol_um for p, e in zip(last.position_um, expected, strict=True)):
            return last
    raise AssertionError(f"joints did not follow: {last.position_um if last else None} vs {expected}")


def test_sliders_moved_on_the_telehand_are_followed_by_the_deltahand(tmp_path: Path) -> None:
    with VirtualTeleHand(mode="realtime", eeprom=tmp_path / "tele.eeprom") as tele, VirtualDeltaHand(
        mode="realtime", twin=f"dev:{tele.uart1}", storage=tmp_path / "flash.bin"
    ) as hand, Device(tele.uart0, timeout=2.0) as tdev, Device(hand.host, timeout=2.0) as ddev:
        tdev.set_param("TWIN_ENABLE", 1)
        ddev.set_mode(m.Mode.TWIN)
        for pose in range(2):
            mm = [4.0 + ((s * 5 + pose * 7) % 12) for s in range(12)]  # 4..15 mm, within the limits
            for s, v in enumerate(mm):
                tele.set_slider_mm(s, v)
            expected = [0.0] * 12
            for s, v in enumerate(mm):
                expected[JOINT_OF_SLIDER[s]] = v * 1000.0
            st = wait_positions(ddev, expected, tol_um=250.0, timeout_s=5.0)
            assert st.mode == m.Mode.TWIN
        stats = ddev.stats(m.Port.TWIN)
        assert stats.rx_frames >= 200 and stats.err_crc == 0 and stats.rx_lost == 0
