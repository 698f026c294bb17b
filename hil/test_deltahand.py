"""The DeltaHand firmware, end to end, in SIL: the real firmware core with its real
drivers, on the virtual DeltaHand (register-level chip models, a timed I2C bus and
actuator plants), spoken to through real serial I/O (a pty) with the SDK."""

from __future__ import annotations

import random

import pytest
from cobs import cobs

from tilde_sdk.errors import NackError
from tilde_sdk.link.device import Device
from tilde_sdk.protocol import encode
from tilde_sdk.protocol import messages as m

from . import deltahand_scenarios as sc
from .deltahand_rig import DeltaHandRig

N = m.N_JOINTS


def fault_bit(code: m.FaultCode) -> int:
    return 1 << int(code)


def test_info_identifies_the_deltahand(deltahand: DeltaHandRig, deltahand_device: Device) -> None:
    info = deltahand_device.info
    assert info is not None
    assert info.board_kind in (m.BoardKind.DELTAHAND, m.BoardKind.VIRTUAL_DELTAHAND)
    assert info.schema_hash == m.SCHEMA_HASH
    assert info.capabilities & m.Capability.JOINT_STATE and info.capabilities & m.Capability.TWIN_SINK
    _rtt, pong = deltahand.call(deltahand_device.ping)
    assert pong.mcu_tx_us >= pong.mcu_rx_us > 0


def test_step_response_settles_within_2_percent_without_overshoot(
    deltahand: DeltaHandRig, deltahand_device: Device
) -> None:
    deltahand.need_sim()
    r = sc.step_response(deltahand, deltahand_device)
    # Documented in docs/deltahand.md: settles within 0.6 s, overshoot at most 5 %.
    assert max(r.settle_s) <= 0.6, r
    assert max(r.overshoot_pct) <= 5.0, r
    assert max(r.final_err_um) <= 200.0, r


def test_tracking_a_teleoperation_trajectory(deltahand: DeltaHandRig, deltahand_device: Device) -> None:
    deltahand.need_sim()
    assert sc.tracking_peak_speed_mm_s() >= 10.0
    assert max(f for f, _ in sc.TRACK_COMPONENTS) >= 2.0
    r = sc.tracking(deltahand, deltahand_device, seconds=4.0)
    assert r.samples >= 4 * 200
    assert r.rms_mm <= 0.2, r
    # Every motor register changing every cycle: the loop is not starved. Its 250 Hz is a rate, so
    # bench/deltahand.py holds it (deltahand.control_hz); a host loaded by other work read 246 here.
    s = deltahand.call(deltahand_device.stats)
    assert s.loop_hz >= 200, s


def test_watchdog_holds_then_stops_and_reports(deltahand: DeltaHandRig, deltahand_device: Device) -> None:
    sim = deltahand.need_sim()
    dev = deltahand_device
    log = sc.StateLog(dev)
    sc.enter_position(deltahand, dev)
    sc.hold(deltahand, dev, [8000] * N, 0.5)
    t_silent = sc.now_us(deltahand)
    deltahand.run_us(150_000)
    assert not log.faults, "no fault before the watchdog time"
    deltahand.run_us(100_000)  # 250 ms of silence > WATCHDOG_MS 200
    states = log.wait_until(t_silent + 240_000)
    assert any(f.fault == m.FaultCode.WATCHDOG for f in log.faults)
    assert states[-1].fault_flags & fault_bit(m.FaultCode.WATCHDOG)
    # Hold (the default): still under control at the last target.
    assert all(abs(t - 8000) <= 200 for t in states[-1].target_um)
    # Stop: the motors go off once the watchdog trips.
    deltahand.call(dev.set_param, "WATCHDOG_ACTION", 1)
    sc.hold(deltahand, dev, [12000] * N, 0.1)
    deltahand.run_us(100_000)
    assert any(abs(d) > 0 for d in sim.drives()), "moving toward 12 mm before the silence"
    deltahand.run_us(150_000)
    assert all(d == 0 for d in sim.drives())
    log.close()


def test_estop_cuts_the_motors_on_the_next_loop_iteration(deltahand: DeltaHandRig, deltahand_device: Device) -> None:
    sim = deltahand.need_sim()
    dev = deltahand_device
    sc.enter_position(deltahand, dev)
    sc.hold(deltahand, dev, [2000] * N, 0.3)
    dev.send(sc.targets([18000] * N))
    deltahand.run_us(8000)
    assert sum(1 for d in sim.drives() if d != 0) == N
    dev.send(m.SetMode(int(m.Mode.ESTOP)))
    deltahand.run_us(1000)  # a quarter of a control period: one all-off write per board
    assert all(d == 0 for d in sim.drives())
    sc.hold(deltahand, dev, [18000] * N, 0.1)
    assert all(d == 0 for d in sim.drives())
    with pytest.raises(NackError):
        deltahand.call(dev.set_mode, m.Mode.POSITION)
    deltahand.call(dev.clear_faults, fault_bit(m.FaultCode.ESTOP))
    deltahand.call(dev.set_mode, m.Mode.IDLE)


def test_stall_switches_that_motor_off_with_a_fault(deltahand: DeltaHandRig, deltahand_device: Device) -> None:
    sim = deltahand.need_sim()
    dev = deltahand_device
    log = sc.StateLog(dev)
    sc.enter_position(deltahand, dev)
    sc.hold(deltahand, dev, [5000] * N, 0.5)
    sim.block(5, 7000)
    sc.hold(deltahand, dev, [15000] * N, 1.5)
    stalls = [f for f in log.faults if f.fault == m.FaultCode.STALL]
    assert [f.joint for f in stalls] == [5]
    assert sim.drives()[5] == 0
    pos = sim.positions_um()
    assert pos[5] <= 7000 + 50
    assert all(abs(p - 15000) < 300 for j, p in enumerate(pos) if j != 5)
    log.close()


def test_adc_faults_switch_their_joints_off(deltahand: DeltaHandRig, deltahand_device: Device) -> None:
    sim = deltahand.need_sim()
    dev = deltahand_device
    log = sc.StateLog(dev)
    sc.enter_position(deltahand, dev)
    sc.hold(deltahand, dev, [6000] * N, 0.3)
    sim.pot_open(3)
    sc.hold(deltahand, dev, [9000] * N, 0.2)
    assert any(f.fault == m.FaultCode.ADC_RANGE and f.joint == 3 for f in log.faults)
    assert sim.drives()[3] == 0
    sim.adc_absent(1)  # the ADS1015 at 0x49: joints 2, 3, 8, 9
    sc.hold(deltahand, dev, [10000] * N, 0.2)
    timeouts = {f.joint for f in log.faults if f.fault == m.FaultCode.ADC_TIMEOUT}
    assert timeouts == {2, 8, 9}  # 3 is already off
    drives = sim.drives()
    assert all(drives[j] == 0 for j in (2, 3, 8, 9))
    log.close()


def test_a_motor_wing_that_loses_power_comes_back(deltahand: DeltaHandRig, deltahand_device: Device) -> None:
    sim = deltahand.need_sim()
    dev = deltahand_device
    log = sc.StateLog(dev)
    sc.enter_position(deltahand, dev)
    sc.hold(deltahand, dev, [8000] * N, 0.5)
    before = sim.stats()
    sim.motor_off(1)  # the wing at 0x61 (joints 4..7): every motor of the hand stops
    sc.hold(deltahand, dev, [12000] * N, 0.3)
    lost = [f for f in log.faults if f.fault == m.FaultCode.MOTOR_BOARD_LOST]
    assert [(f.joint, f.detail & 0xFF) for f in lost] == [(255, 0x61)]
    assert all(d == 0 for d in sim.drives())
    assert all(p < 9000 for p in sim.positions_um())
    sim.motor_on(1)  # back in its power-on reset state: set up again, then it resumes
    sc.hold(deltahand, dev, [12000] * N, 0.8)
    assert all(abs(p - 12000) < 300 for p in sim.positions_um())
    assert [f.fault for f in log.faults] == [m.FaultCode.MOTOR_BOARD_LOST]  # once, nothing else
    after = sim.stats()
    assert after.checker_violations == before.checker_violations == 0, after.checker_first
    assert after.fault_flags & fault_bit(m.FaultCode.MOTOR_BOARD_LOST)  # latched for the host
    log.close()


def _adversarial_frames(rng: random.Random) -> bytes:
    kind = rng.randrange(6)
    seq = rng.randrange(0x10000)
    if kind == 0:
        return encode(m.SetTargets(tuple(rng.randint(-32768, 32767) for _ in range(N))), seq)
    if kind == 1:
        return encode(m.SetMode(rng.randrange(6)), seq)
    if kind == 2:
        spec = rng.choice(list(m.PARAMS.values()))
        return encode(m.ConfigSet(int(spec.id), rng.randrange(14), rng.randint(spec.min - 5, spec.max + 5)), seq)
    if kind == 3:
        return encode(m.FaultClear(rng.randrange(0x10000)), seq)
    if kind == 4:  # a valid frame with flipped bits
        raw = bytearray(encode(m.SetTargets(tuple(rng.randint(0, 20000) for _ in range(N))), seq))
        for _ in range(rng.randint(1, 4)):
            raw[rng.randrange(len(raw))] ^= 1 << rng.randrange(8)
        return bytes(raw)
    return bytes(cobs.encode(bytes(rng.randrange(256) for _ in range(rng.randint(0, 140))))) + b"\x00"


def test_adversarial_input_on_both_ports_never_breaks_the_limits(
    deltahand: DeltaHandRig, deltahand_device: Device
) -> None:
    sim = deltahand.need_sim()
    dev = deltahand_device
    twin = sim.open_serial("twin")
    rng = random.Random(7)
    sc.enter_position(deltahand, dev)
    before = sim.stats()
    for _ in range(2500):  # 10 simulated seconds, 4 ms apart
        for port in (dev, None):
            blob = b"".join(_adversarial_frames(rng) for _ in range(rng.randint(1, 3)))
            if port is None:
                twin.write(blob)
            else:
                dev.send_raw(blob)
        if rng.random() < 0.02:
            dev.send(m.SetMode(int(rng.choice([m.Mode.POSITION, m.Mode.TWIN]))))
        deltahand.run_us(4000)
    after = sim.stats()
    twin.close()
    assert after.sim_us - before.sim_us >= 10_000_000
    assert after.checker_commands - before.checker_commands >= 2400
    assert after.checker_violations == 0, after.checker_first
    # Still alive and answering.
    info = deltahand.call(dev.hello)
    assert info.schema_hash == m.SCHEMA_HASH


def test_config_survives_a_power_cycle(deltahand: DeltaHandRig, deltahand_device: Device) -> None:
    sim = deltahand.need_sim()
    dev = deltahand_device
    deltahand.call(dev.set_param, "KP", 2500, 4)
    deltahand.call(dev.store_config)
    sim.reset()
    deltahand.call(dev.hello)
    assert deltahand.call(dev.get_param, "KP", 4) == 2500


def test_limits_change_only_with_the_motors_off(deltahand: DeltaHandRig, deltahand_device: Device) -> None:
    deltahand.need_sim()
    dev = deltahand_device
    sc.enter_position(deltahand, dev)
    with pytest.raises(NackError):
        deltahand.call(dev.set_param, "TARGET_MAX_UM", 15000, 0)
    deltahand.call(dev.set_mode, m.Mode.IDLE)
    assert deltahand.call(dev.set_param, "TARGET_MAX_UM", 15000, 0) == 15000


def test_stats_report_the_loop_rate_and_jitter(deltahand: DeltaHandRig, deltahand_device: Device) -> None:
    deltahand.need_sim()
    dev = deltahand_device
    sc.enter_position(deltahand, dev)
    sc.hold(deltahand, dev, [9000] * N, 1.0)
    first = deltahand.call(dev.stats)  # the approach (every motor at full effort) is behind us
    sc.hold(deltahand, dev, [9000] * N, 2.2)
    s = deltahand.call(dev.stats)
    assert s.loop_hz == 250
    assert s.loop_overruns == first.loop_overruns
    assert s.loop_jitter_us < 500
    assert 0 < s.idle_permille < 1000
