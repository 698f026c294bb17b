"""Safe engage on the virtual rig: a large mismatch is refused with the joints named and
nothing moves; a small one is ramped in bounded steps (checked in the DeltaHand's own
JOINT_STATE targets) and then handed over to following."""

from __future__ import annotations

import itertools
import time
from collections.abc import Iterator

import numpy as np
import pytest
from rig_poses import Boards, rig_boards, tele_at

from tilde_sdk.link.subscriptions import Received
from tilde_sdk.protocol import messages as m
from tilde_sdk.twin import EngageProgress, EngageRefused, EngageTimeout, engage


@pytest.fixture
def wired() -> Iterator[Boards]:
    with rig_boards(True, [10.0] * 12) as boards:  # the virtual DeltaHand starts at 10 mm
        yield boards


def test_a_large_mismatch_is_refused_with_the_joints_named(wired: Boards) -> None:
    rig, tele, hand = wired
    pose = [10.0] * 12
    pose[2], pose[7] = 18.0, 4.5  # 8 mm and 5.5 mm off; the rest matches
    rig.operator.set_joints_mm(pose)
    tele_at(tele, pose)
    before = hand.wait_for(m.JointState)
    with pytest.raises(EngageRefused) as ei:
        engage(tele, hand, "direct")
    e = ei.value
    assert e.mismatch.over(4.0) == (2, 7)
    rows = e.mismatch.rows(4.0)
    assert [r.joint for r in rows if not r.ok] == [2, 7]
    assert rows[2].tele_mm == pytest.approx(18.0, abs=0.1) and rows[2].hand_mm == pytest.approx(10.0, abs=0.1)
    assert rows[2].mismatch_mm == pytest.approx(8.0, abs=0.15) and rows[7].mismatch_mm == pytest.approx(-5.5, abs=0.15)
    text = str(e)
    assert "joints 2, 7 differ by more than 4 mm" in text
    lines = text.splitlines()
    assert sum("too far" in ln for ln in lines) == 2 and len(lines) == 2 + 12
    after = hand.wait_for(m.JointState)
    assert after.mode == m.Mode.IDLE == before.mode  # nothing moved, the direct path undone
    assert not tele.twin_enabled()


def test_a_small_mismatch_is_ramped_in_bounded_steps_then_followed(wired: Boards) -> None:
    rig, tele, hand = wired
    pose = [12.0] * 6 + [8.0] * 6  # 2 mm off everywhere
    rig.operator.set_joints_mm(pose)
    tele_at(tele, pose)
    states: list[m.JointState] = []

    def keep(rec: Received) -> None:
        assert isinstance(rec.message, m.JointState)
        states.append(rec.message)

    progress: list[EngageProgress] = []
    step, tick_hz = 0.05, 100.0  # 5 mm/s: a tenth of the board's slew limit, so the ramp shows
    unsubscribe = hand.subscribe(m.JointState, keep)
    t0 = time.monotonic()
    engaged = engage(tele, hand, "direct", max_step_mm=step, tick_hz=tick_hz, on_progress=progress.append)
    ramp_s = time.monotonic() - t0
    unsubscribe()
    print(f"\nramp of 2 mm at {step * tick_hz:g} mm/s: {engaged.report.ticks} ticks, {ramp_s:.2f} s")

    phases = [p.phase for p in progress]
    assert phases[0] == "check" and phases[-1] == "following" and set(phases[1:-1]) == {"ramp"}
    sent = np.asarray([progress[0].target_mm] + [p.target_mm for p in progress if p.phase == "ramp"])
    assert np.abs(np.diff(sent, axis=0)).max() <= step + 1e-9
    assert engaged.report.largest_step_mm <= step + 1e-9
    assert ramp_s >= 0.9 * 2.0 / (step * tick_hz)

    # The board's own commanded targets move by one host step per change: the ramp, not
    # the board's 0.2 mm-per-step slew limit, sets the pace (an unramped jump would show
    # 200 um changes). Most, not all: a simulator stalled by a loaded host takes a few
    # host steps at once.
    ramp = [s for s in states if s.mode == m.Mode.POSITION]
    assert len(ramp) > 50
    changes = [
        max(abs(x - y) for x, y in zip(a.target_um, b.target_um, strict=True)) for a, b in itertools.pairwise(ramp)
    ]
    moves = [d for d in changes if d > 0]
    small = sum(d <= step * 1000 + 5 for d in moves) / len(moves)
    assert small >= 0.7, sorted(moves)
    assert float(np.median(moves)) <= step * 1000 + 5
    first = np.asarray(ramp[0].target_um)
    last = np.asarray(ramp[-1].target_um)
    # The ramp got there: its last target is the TeleHand's pose as read (ADC steps of ~20 um).
    assert np.abs(sent[-1] - np.asarray(engaged.report.final.tele_mm)).max() < 1e-9
    assert np.abs(sent[-1] - np.asarray(pose)).max() < 0.06
    # The board's last POSITION-mode frame may trail the host by the few steps a loaded host
    # delivers late, before the switch to TWIN.
    assert np.abs(last - np.asarray(pose) * 1000).max() <= 4 * step * 1000 + 10
    assert np.abs(last - first).max() > 1800

    assert engaged.report.final.max_abs_mm <= 0.5
    assert hand.mode() == m.Mode.TWIN
    rig.operator.set_joints_mm([11.0] * 12)
    hand.wait_for(m.JointState, lambda s: max(abs(p - 11000) for p in s.position_um) < 300, timeout=2.0)
    engaged.stop()


def test_an_operator_outrunning_the_ramp_times_out(wired: Boards) -> None:
    rig, tele, hand = wired
    rig.operator.set_joints_mm([12.0] * 12)
    tele_at(tele, [12.0] * 12)
    with pytest.raises(EngageTimeout, match="did not reach") as ei:
        engage(tele, hand, "direct", max_step_mm=0.01, timeout_s=0.3)
    assert ei.value.mismatch.max_abs_mm > 1.0
    assert hand.mode() == m.Mode.POSITION  # holding where the ramp left it
    assert not tele.twin_enabled()
