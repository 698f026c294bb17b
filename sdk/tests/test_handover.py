"""DAgger handover on the virtual rig: a stand-in policy drives the DeltaHand in POSITION
mode; the handover shows per-joint mismatch, waits until the operator has matched the
hand for the hold time, and only then engages the person (direct and relayed)."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator

import pytest
from rig_poses import Boards, hand_at, rig_boards

from tilde_sdk.clients.deltahand import DeltaHand
from tilde_sdk.protocol import messages as m
from tilde_sdk.twin import Handover, HandoverTimeout, HandoverUpdate, Relay

POLICY_POSE = [9.0, 11.0, 10.0] * 4


class Policy:
    """Sends one fixed pose at 100 Hz, as a policy's runner would, until stopped."""

    def __init__(self, hand: DeltaHand) -> None:
        self.hand = hand
        self._stop = threading.Event()
        hand.position_mode()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.01):
            self.hand.set_targets(POLICY_POSE)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()


def _boards(wired: bool) -> Iterator[Boards]:
    off = list(POLICY_POSE)
    off[4] += 5.0  # the person is 5 mm off on joint 4
    with rig_boards(wired, off, wait=False) as boards:
        yield boards


@pytest.fixture
def wired() -> Iterator[Boards]:
    yield from _boards(True)


@pytest.fixture
def unwired() -> Iterator[Boards]:
    yield from _boards(False)


def test_handover_waits_for_the_person_to_match_then_relays(unwired: Boards) -> None:
    rig, tele, hand = unwired
    policy = Policy(hand)
    hand_at(hand, POLICY_POSE, tol_mm=0.2)
    ho = Handover(tele, hand, mode="relay", threshold_mm=1.0, hold_s=0.4)
    first = ho.snapshot()
    assert first.over() == (4,) and first.rows()[4].mismatch_mm == pytest.approx(5.0, abs=0.2)
    assert "too far" in first.table().splitlines()[1 + 4]

    moved_at: list[float] = []

    def person_matches() -> None:
        rig.operator.set_joints_mm(POLICY_POSE)
        moved_at.append(time.monotonic())

    threading.Timer(0.5, person_matches).start()
    updates: list[HandoverUpdate] = []
    done = ho.wait(timeout=5.0, on_update=updates.append)
    assert moved_at and done.matched and done.mismatch.max_abs_mm <= 1.0
    assert time.monotonic() - moved_at[0] >= 0.4  # held for hold_s after the move
    assert not updates[0].mismatch.ok and updates[0].mismatch.over() == (4,)
    assert any(u.mismatch.ok and not u.matched for u in updates)  # holding, not yet handed over
    assert hand.mode() == m.Mode.POSITION

    policy.stop()
    engaged = ho.engage()
    assert isinstance(engaged.follower, Relay) and engaged.follower.running
    rig.operator.set_joints_mm([12.0] * 12)
    hand.wait_for(m.JointState, lambda s: max(abs(p - 12000) for p in s.position_um) < 300, timeout=2.0)
    engaged.stop()


def test_handover_times_out_naming_the_joints_then_engages_direct(wired: Boards) -> None:
    rig, tele, hand = wired
    policy = Policy(hand)
    hand_at(hand, POLICY_POSE, tol_mm=0.2)
    ho = Handover(tele, hand, mode="direct", threshold_mm=1.0, hold_s=0.2)
    with pytest.raises(HandoverTimeout, match="joints 4 still off") as ei:
        ho.wait(timeout=0.4)
    assert ei.value.mismatch.over(1.0) == (4,)
    assert hand.mode() == m.Mode.POSITION  # the policy still has the hand

    rig.operator.set_joints_mm([p + 0.3 for p in POLICY_POSE])
    ho.wait(timeout=3.0)
    policy.stop()
    engaged = ho.engage()
    assert hand.mode() == m.Mode.TWIN and engaged.report.link is not None
    assert engaged.report.final.max_abs_mm <= 0.5
    engaged.stop()
