"""The fuzz suite against the boards: real ones when --deltahand-port / --telehand-port
are given, the virtual ones otherwise (the DeltaHand in lockstep, its time pumped while
the fuzz runs; the TeleHand in fast mode). See tilde_sdk/tools/fuzz/ for what must hold.

    pytest hil/test_fuzz.py --deltahand-port /dev/serial/by-id/usb-Adafruit_Feather_M0_...

On a real DeltaHand the fuzz switches it to POSITION and sends slow sine targets inside
TARGET_MIN_UM..TARGET_MAX_UM (and hostile ones outside them, which it must clamp): the
fingers move. It goes back to IDLE afterwards."""

from __future__ import annotations

from tilde_sdk.link.device import Device
from tilde_sdk.tools.fuzz import EXPECT, FuzzReport, run_fuzz

from .conftest import TeleHandRig
from .deltahand_rig import DeltaHandRig

SECONDS = 5.0


def _check(r: FuzzReport) -> None:
    print("\n" + r.render())
    assert r.ok, r.failures
    assert set(r.items_by_kind) == set(EXPECT)
    if r.exact:
        assert r.expected == r.observed


def test_fuzz_deltahand(deltahand: DeltaHandRig, deltahand_device: Device) -> None:
    with deltahand.pumping():
        r = run_fuzz(deltahand_device, seconds=SECONDS, seed=11)
    _check(r)
    assert r.limits is not None and r.targets_checked > 0 and r.target_violations == 0
    if deltahand.sim is not None:
        s = deltahand.sim.stats()
        assert s.checker_violations == 0, s.checker_first
        assert r.exact, "the virtual board loses no bytes: the counts must be exact"


def test_fuzz_telehand(telehand: TeleHandRig, telehand_device: Device) -> None:
    r = run_fuzz(telehand_device, seconds=SECONDS, seed=12)
    _check(r)
    if telehand.sim is not None:
        assert r.exact, "the virtual board loses no bytes: the counts must be exact"
