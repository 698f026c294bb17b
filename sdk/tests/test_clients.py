"""Every DeltaHand and TeleHand client method through the real serial path, against the
virtual boards (the real DeltaHand firmware core on its plant model, the real TeleHand
image in simavr). One rig for the module; each test leaves the boards as it found them."""

from __future__ import annotations

import itertools
import time
from collections.abc import Iterator

import numpy as np
import pytest
from rig_poses import Boards, hand_at, tele_at

from tilde_sdk.clients.deltahand import DeltaHand, Limits, WrongBoardError
from tilde_sdk.clients.telehand import Calibration, TeleHand
from tilde_sdk.errors import NackError
from tilde_sdk.protocol import Message
from tilde_sdk.protocol import messages as m
from tilde_sdk.sim.rig import SLIDER_OF_JOINT, VirtualRig

POSE = [8.0, 12.0, 10.0, 11.0, 9.0, 13.0, 10.5, 7.5, 12.5, 9.5, 11.5, 8.5]
DEFAULT_LIMITS = Limits((1.0,) * 12, (19.0,) * 12, 50.0)


@pytest.fixture(scope="module")
def rig() -> Iterator[VirtualRig]:
    with VirtualRig(wired=False) as r:
        yield r


@pytest.fixture(scope="module")
def clients(rig: VirtualRig) -> Iterator[tuple[TeleHand, DeltaHand]]:
    with TeleHand(rig.telehand_port, timeout=2.0) as tele, DeltaHand(rig.deltahand_port, timeout=2.0) as hand:
        yield tele, hand


@pytest.fixture
def boards(rig: VirtualRig, clients: tuple[TeleHand, DeltaHand]) -> Iterator[Boards]:
    tele, hand = clients
    yield rig, tele, hand
    hand.clear_faults()
    hand.idle()


def stream_to(hand: DeltaHand, pose_mm: list[float], seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:  # inside the 200 ms watchdog
        hand.set_targets(pose_mm)
        time.sleep(0.02)


def test_each_client_refuses_the_other_board() -> None:
    with VirtualRig(wired=False) as rig:
        with pytest.raises(WrongBoardError, match=r"is a (VIRTUAL_)?TELEHAND, not a DeltaHand"):
            DeltaHand(rig.telehand_port)
        with pytest.raises(WrongBoardError, match=r"is a (VIRTUAL_)?DELTAHAND, not a TeleHand"):
            TeleHand(rig.deltahand_port)


# ---- DeltaHand -----------------------------------------------------------------------


def test_state_positions_and_fingertips(boards: Boards) -> None:
    rig, _tele, hand = boards
    st = hand.joint_state()
    assert isinstance(st, m.JointState) and st.mode == m.Mode.IDLE
    pos = hand.positions_mm()
    assert pos.shape == (12,)
    assert np.abs(pos - np.asarray(rig.deltahand_sim.positions_um()) / 1000).max() < 0.1  # the plants' truth
    tips = hand.fingertips()
    assert tips.shape == (4, 3)
    assert np.abs(tips - hand.kinematics.fk(hand.positions_mm())).max() < 0.5


def test_limits_are_read_written_and_enforced(boards: Boards) -> None:
    _rig, _tele, hand = boards
    assert hand.limits(refresh=True) == DEFAULT_LIMITS
    lim = hand.set_limits(min_mm=2.0, max_mm=[18.0] * 11 + [17.5], slew_mm_s=40.0)
    assert lim == Limits((2.0,) * 12, (18.0,) * 11 + (17.5,), 40.0)
    assert hand.get_param("TARGET_MAX_UM", 11) == 17500 and hand.get_param("SLEW_UM_PER_S") == 40000
    with pytest.raises(ValueError, match="expected 1 or 12 values"):
        hand.set_limits(min_mm=[1.0, 2.0])
    hand.position_mode()
    with pytest.raises(NackError, match="BAD_MODE"):  # limits change only while the motors are off
        hand.set_limits(min_mm=1.0)
    hand.idle()
    assert hand.set_limits(min_mm=1.0, max_mm=19.0, slew_mm_s=50.0) == DEFAULT_LIMITS


def test_set_targets_checks_then_moves_the_hand(boards: Boards) -> None:
    _rig, _tele, hand = boards
    with pytest.raises(ValueError, match=r"expected shape \(4, 3\) or \(12,\)"):
        hand.set_targets([10.0] * 5)
    with pytest.raises(ValueError, match="not finite at joints"):
        hand.set_targets([10.0] * 11 + [float("nan")])
    with pytest.raises(ValueError, match=r"outside the 0\.\.20 mm stroke at joints"):
        hand.set_targets([10.0] * 11 + [25.0])
    with pytest.raises(ValueError, match="pass clip=True"):
        hand.set_targets([0.5] + [10.0] * 11)
    assert hand.set_targets([0.5] + [10.0] * 11, clip=True)[0] == 1000
    hand.position_mode()
    assert hand.set_targets(np.asarray(POSE).reshape(4, 3)) == tuple(round(v * 1000) for v in POSE)
    stream_to(hand, POSE, 0.4)
    st = hand_at(hand, POSE, timeout=2.0)
    assert list(st.target_um) == [round(v * 1000) for v in POSE]


def test_move_fingertips_goes_through_ik(boards: Boards) -> None:
    _rig, _tele, hand = boards
    tips = hand.kinematics.fk(np.asarray(POSE))
    sent = hand.move_fingertips(tips)
    assert np.abs(np.asarray(sent) - np.asarray(POSE) * 1000).max() <= 2
    hand.position_mode()
    end = time.monotonic() + 0.4
    while time.monotonic() < end:
        hand.move_fingertips(tips)
        time.sleep(0.02)
    hand_at(hand, POSE, timeout=2.0)
    assert np.abs(hand.fingertips() - tips).max() < 1.0


def test_modes_hold_idle_estop_and_twin(boards: Boards) -> None:
    rig, _tele, hand = boards
    assert hand.mode() == m.Mode.IDLE
    before = np.asarray(rig.deltahand_sim.positions_um())
    hand.position_mode(hold=True)
    st = hand.wait_for(m.JointState)
    assert st.mode == m.Mode.POSITION
    assert max(abs(t - p) for t, p in zip(st.target_um, st.position_um, strict=True)) < 60  # held where it is
    time.sleep(0.2)
    assert np.abs(np.asarray(rig.deltahand_sim.positions_um()) - before).max() < 100  # nothing moved
    hand.twin_mode()
    assert hand.mode() == m.Mode.TWIN
    hand.idle()
    assert hand.mode() == m.Mode.IDLE
    hand.estop()
    assert hand.mode() == m.Mode.ESTOP
    assert m.FaultCode.ESTOP in [f.code for f in hand.faults()]
    with pytest.raises(NackError, match="FAULT_ACTIVE"):
        hand.idle()
    hand.clear_faults()
    hand.idle()
    assert hand.mode() == m.Mode.IDLE


def test_enter_mode_right_after_a_reset(boards: Boards) -> None:
    rig, _tele, hand = boards
    rig.deltahand_sim.reset()
    hand.enter_mode(m.Mode.POSITION)  # BUSY until the first control cycle, retried by the Device
    assert hand.mode() == m.Mode.POSITION


def test_gains_read_and_set_per_joint(boards: Boards) -> None:
    _rig, _tele, hand = boards
    g = hand.gains()
    kp0 = m.PARAMS[int(m.ParamId.KP)].default_for(0)
    assert g.kp == (kp0,) * 12 and len(g.ki) == len(g.kd) == len(g.kff) == 12
    g2 = hand.set_gains(kp=2500, kd=5, joints=[0, 3])
    assert g2.kp[0] == g2.kp[3] == 2500 and g2.kp[1] == kp0 and g2.kd[3] == 5 and g2.kd[4] == g.kd[4]
    assert hand.set_gains(kp=kp0, kd=g.kd[0], joints=[0, 3]) == g


def test_faults_carry_their_joint_and_reason(boards: Boards) -> None:
    rig, _tele, hand = boards
    hand.position_mode()
    hand.wait_for(m.JointState, lambda s: bool(s.fault_flags & (1 << int(m.FaultCode.WATCHDOG))), timeout=1.0)
    wd = [f for f in hand.faults() if f.code == m.FaultCode.WATCHDOG]
    assert wd and "no valid target arrived" in str(wd[0]) and wd[0].joint is None
    seen: list[Message] = []
    unsubscribe = hand.subscribe(m.Fault, lambda rec: seen.append(rec.message))  # before the cause: none missed
    rig.deltahand_sim.pot_open(5)
    deadline = time.monotonic() + 2.0
    while not any(isinstance(f, m.Fault) and f.fault == m.FaultCode.ADC_RANGE for f in seen):
        assert time.monotonic() < deadline, f"no ADC_RANGE FAULT within 2 s (got {seen})"
        time.sleep(0.01)
    unsubscribe()
    fault = next(f for f in seen if isinstance(f, m.Fault) and f.fault == m.FaultCode.ADC_RANGE)
    assert fault.joint == 5
    hand.wait_for(m.JointState)  # faults() reads the flags from the state after it
    rng = [f for f in hand.faults() if f.code == m.FaultCode.ADC_RANGE]
    assert rng and rng[0].joint == 5
    assert str(rng[0]).startswith("ADC_RANGE on joint 5 (finger 1, actuator 2): the position reading")
    rig.deltahand_sim.pot_ok(5)
    hand.idle()
    for _ in range(20):  # until the reading is back in range, clearing raises it again
        hand.clear_faults()
        if hand.wait_for(m.JointState).fault_flags == 0 and hand.wait_for(m.JointState).fault_flags == 0:
            break
    assert hand.faults() == []


# ---- TeleHand ------------------------------------------------------------------------


def test_sliders_joints_and_raw(boards: Boards) -> None:
    rig, tele, _hand = boards
    rig.operator.set_joints_mm(POSE)
    tele_at(tele, POSE)
    s = tele.sliders()
    assert isinstance(s, m.Sliders)
    assert np.abs(tele.joints_mm() - np.asarray(POSE)).max() < 0.1  # joint order, default calibration
    raw = tele.raw()
    for j, mm in enumerate(POSE):  # slider order
        assert raw[SLIDER_OF_JOINT[j]] == pytest.approx(mm / 20 * 1023, abs=5)
    frames = []
    for f in tele.slider_stream():
        frames.append(f)
        if len(frames) == 50:
            break
    times = [f.mcu_time_us for f in frames]
    assert all(b > a for a, b in itertools.pairwise(times))
    assert (times[-1] - times[0]) / 49 == pytest.approx(1000, rel=0.1)  # SLIDERS_HZ 1000


def test_calibration_read_and_written(boards: Boards) -> None:
    rig, tele, _hand = boards
    cal = tele.calibration()
    assert cal == Calibration.defaults()
    rig.operator.set_joints_mm(POSE)
    tele_at(tele, POSE)
    flipped = Calibration(cal.raw_min, cal.raw_max, (True, *cal.invert[1:]), cal.joint_map)
    tele.write_calibration(flipped, save=False)
    assert tele.calibration() == flipped
    j = cal.joint_map[0]
    tele_at(tele, [20.0 - v if k == j else v for k, v in enumerate(POSE)])  # slider 0 now reads backwards
    assert tele.sliders().status & (1 << 3)  # CONFIG_DIRTY: not saved
    tele.write_calibration(cal, save=False)
    assert tele.calibration() == cal


def test_twin_forwarding_switch(boards: Boards) -> None:
    _rig, tele, _hand = boards
    assert not tele.twin_enabled()
    tele.set_twin(True)
    assert tele.twin_enabled()
    a = tele.stats(m.Port.TWIN)
    time.sleep(0.1)
    b = tele.stats(m.Port.TWIN)
    assert (b.tx_frames - a.tx_frames) / ((b.uptime_us - a.uptime_us) / 1e6) == pytest.approx(1000, rel=0.1)
    tele.set_twin(False)
    assert not tele.twin_enabled()
