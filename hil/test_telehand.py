"""The TeleHand firmware, end to end: the real Mega image in simavr (or a real board),
spoken to through real serial I/O with the SDK."""

from __future__ import annotations

import random

import pytest
from cobs import cobs

from tilde_sdk.link.device import Device
from tilde_sdk.protocol import StreamDecoder, encode
from tilde_sdk.protocol import messages as m
from tilde_sdk.sim.telehand_sim import SLIDER_PINS, SUPPLY_MV

from .conftest import TeleHandRig

_MAP_DEFAULT = m.PARAMS[int(m.ParamId.CAL_JOINT_MAP)].default
assert isinstance(_MAP_DEFAULT, tuple)
REFERENCE_MAP: tuple[int, ...] = _MAP_DEFAULT


def counts_of(mv: int) -> int:
    """The ideal 10-bit reading of a pin at `mv` with AVcc = 5 V (datasheet: V * 1024 / Vref)."""
    return min(mv * 1024 // SUPPLY_MV, 1023)


def settled_sliders(rig: TeleHandRig, dev: Device) -> m.Sliders:
    """A SLIDERS frame taken after the filter has settled (200 simulated ms)."""
    rig.wait_sim_us(200_000)
    return dev.wait_for(m.Sliders, timeout=5.0)


def test_info_identifies_the_telehand(telehand_device: Device) -> None:
    info = telehand_device.info
    assert info is not None
    assert info.board_kind == m.BoardKind.TELEHAND
    assert info.schema_hash == m.SCHEMA_HASH
    assert info.n_joints == 12
    assert info.capabilities & m.Capability.SLIDERS and info.capabilities & m.Capability.TWIN_SOURCE


def test_calibrated_values_arrive_in_joint_order_with_inversion(telehand: TeleHandRig, telehand_device: Device) -> None:
    sim = telehand.need_sim()
    dev = telehand_device
    rng = random.Random(3)
    mvs = [rng.randint(200, 4800) for _ in range(12)]
    for slider, mv in enumerate(mvs):
        sim.set_mv(SLIDER_PINS[slider], mv)
    inverted = {2, 9}
    dev.set_param("DEADBAND_COUNTS", 0)  # the hysteresis would hold values up to 1.5 counts off
    for slider in inverted:
        dev.set_param("CAL_INVERT", 1, index=slider)
    dev.set_param("CAL_RAW_MIN", 100, index=4)
    dev.set_param("CAL_RAW_MAX", 900, index=4)
    s = settled_sliders(telehand, dev)
    for slider, mv in enumerate(mvs):
        counts = counts_of(mv)
        assert abs(s.raw[slider] - counts) <= 1, f"slider {slider}: raw {s.raw[slider]}, expected {counts}"
        lo, hi = (100, 900) if slider == 4 else (0, 1023)
        um = (min(max(counts, lo), hi) - lo) * 20000 / (hi - lo)
        if slider in inverted:
            um = 20000 - um
        joint = REFERENCE_MAP[slider]
        per_count = 20000 / (hi - lo)
        assert abs(s.joint_um[joint] - um) <= per_count + 1, (
            f"slider {slider} -> joint {joint}: {s.joint_um[joint]} um, expected {um:.0f} um"
        )


def test_all_sixteen_pins_work_including_a8_to_a15(telehand: TeleHandRig, telehand_device: Device) -> None:
    sim = telehand.need_sim()
    dev = telehand_device
    # Put slider 11 on A15 and slider 0 on A7: pins outside the default map.
    dev.set_param("DEADBAND_COUNTS", 0)
    dev.set_param("SLIDER_PIN", 15, index=11)
    dev.set_param("SLIDER_PIN", 7, index=0)
    sim.set_mv(15, 1234)
    sim.set_mv(7, 4321)
    s = settled_sliders(telehand, dev)
    assert abs(s.raw[11] - counts_of(1234)) <= 1
    assert abs(s.raw[0] - counts_of(4321)) <= 1


def test_calibration_survives_reset_and_corruption_falls_back(telehand: TeleHandRig, telehand_device: Device) -> None:
    sim = telehand.need_sim()
    dev = telehand_device
    assert dev.info is not None and dev.info.status & m.Status.CALIBRATION_DEFAULTS  # blank EEPROM
    dev.set_param("CAL_RAW_MIN", 37, index=3)
    dev.set_param("CAL_INVERT", 1, index=7)
    dev.set_param("TWIN_HZ", 250)
    dev.store_config()
    assert not dev.hello().status & m.Status.CALIBRATION_DEFAULTS
    sim.reset()
    info = dev.hello()
    assert not info.status & m.Status.CALIBRATION_DEFAULTS
    assert dev.get_param("CAL_RAW_MIN", index=3) == 37
    assert dev.get_param("CAL_INVERT", index=7) == 1
    assert dev.get_param("TWIN_HZ") == 250
    # Flip one byte inside the stored record: the board must use defaults and say so.
    byte = sim.eeprom_read(20, 1)
    sim.eeprom_write(20, bytes([byte[0] ^ 0x5A]))
    sim.reset()
    info = dev.hello()
    assert info.status & m.Status.CALIBRATION_DEFAULTS
    assert dev.get_param("CAL_RAW_MIN", index=3) == 0
    assert dev.get_param("TWIN_HZ") == m.PARAMS[int(m.ParamId.TWIN_HZ)].default
    s = dev.wait_for(m.Sliders, timeout=5.0)
    assert s.status & m.Status.CALIBRATION_DEFAULTS


def test_config_errors_are_precise(telehand_device: Device) -> None:
    from tilde_sdk.errors import NackError

    with pytest.raises(NackError) as err:
        telehand_device.set_param("ADC_CLOCK_KHZ", 125)  # 12 conversions a scan at 1 kHz do not fit
    assert err.value.code == m.Error.OUT_OF_RANGE
    assert err.value.detail == m.ParamId.SCAN_HZ
    with pytest.raises(NackError) as err:
        telehand_device.get_param("KP")  # a DeltaHand parameter
    assert err.value.code == m.Error.UNKNOWN_PARAM


class TwinReader:
    """Collects SET_TARGETS frames from the TeleHand's twin UART."""

    def __init__(self, url: str) -> None:
        import serial

        self.port = serial.serial_for_url(url, baudrate=1_000_000, timeout=0.02)
        self.decoder = StreamDecoder()
        self.frames: list[m.SetTargets] = []

    def pump(self) -> None:
        data = self.port.read(self.port.in_waiting or 1)
        for p in self.decoder.feed(data):
            assert isinstance(p.message, m.SetTargets), p.message
            self.frames.append(p.message)

    def drain(self) -> None:
        self.port.reset_input_buffer()
        self.decoder = StreamDecoder()
        self.frames.clear()

    def close(self) -> None:
        self.port.close()


def _slope(points: list[tuple[float, int]]) -> float:
    """Least-squares slope of (x, y) points."""
    n = len(points)
    assert n >= 10, f"only {n} samples in the window"
    mx = sum(x for x, _ in points) / n
    my = sum(y for _, y in points) / n
    sxx = sum((x - mx) ** 2 for x, _ in points)
    return sum((x - mx) * (y - my) for x, y in points) / sxx


def test_twin_mode_forwards_targets_at_rate_while_the_host_stream_goes_on(
    telehand: TeleHandRig, telehand_device: Device
) -> None:
    sim = telehand.need_sim()
    dev = telehand_device
    for slider in range(12):
        sim.set_mv(SLIDER_PINS[slider], 300 + 350 * slider)
    twin = TwinReader(sim.uart1)
    try:
        telehand.wait_sim_us(100_000)
        twin.pump()
        assert twin.frames == [], "twin output before twin mode was enabled"
        dev.set_mode(m.Mode.TWIN)  # TWIN_HZ and SLIDERS_TWIN_HZ at their defaults
        telehand.wait_sim_us(100_000)
        twin.pump()
        twin.frames.clear()
        # Rates are slopes of frame count against simulated time, fitted over the window's
        # last 80 %: a backlog in the pty at the start, or a constant lag, then drops out.
        samples: list[tuple[float, int, int]] = []
        t0 = sim.time_us()
        while (now := sim.time_us()) - t0 < 2_000_000:
            twin.pump()
            samples.append((now / 1e6, len(twin.frames), dev.link.streams["SLIDERS"].frames))
        steady = samples[len(samples) // 5 :]
        rate = _slope([(t, n) for t, n, _ in steady])
        host_rate = _slope([(t, h) for t, _, h in steady])
        twin_hz = m.PARAMS[int(m.ParamId.TWIN_HZ)].default
        host_hz = m.PARAMS[int(m.ParamId.SLIDERS_TWIN_HZ)].default
        assert rate == pytest.approx(twin_hz, rel=0.03), f"twin rate {rate:.1f} Hz"
        assert host_rate == pytest.approx(host_hz, rel=0.03), f"host SLIDERS rate {host_rate:.1f} Hz during twin"
        s = dev.latest(m.Sliders)
        assert s is not None
        last = twin.frames[-1]
        assert last.target_um == s.joint_um, "twin targets differ from the calibrated joints"
        dev.set_mode(m.Mode.IDLE)
        telehand.wait_sim_us(50_000)
        twin.pump()
        twin.frames.clear()
        telehand.wait_sim_us(100_000)
        twin.pump()
        assert twin.frames == [], "twin output continued after twin mode was switched off"
    finally:
        twin.close()


def _mutations(rng: random.Random) -> bytes:
    """A chunk of hostile input: garbage, corrupted frames, oversize runs, valid frames of other boards."""
    kind = rng.randrange(5)
    if kind == 0:
        return bytes(rng.randrange(256) for _ in range(rng.randint(1, 200)))
    frame = bytearray(encode(m.SetTargets(tuple(rng.randint(0, 20000) for _ in range(12))), rng.randrange(65536)))
    if kind == 1:
        i = rng.randrange(len(frame) - 1)
        frame[i] ^= 1 << rng.randrange(8)
        return bytes(frame)
    if kind == 2:
        return bytes(frame[: rng.randint(1, len(frame) - 1)]) + b"\x00"
    if kind == 3:
        return bytes(rng.randint(1, 255) for _ in range(rng.randint(130, 400))) + b"\x00"
    return bytes(cobs.encode(bytes(rng.randrange(256) for _ in range(rng.randint(6, 40))))) + b"\x00"


def test_fuzzed_input_on_both_uarts_is_survived_and_counted(telehand: TeleHandRig, telehand_device: Device) -> None:
    """10 simulated seconds of hostile bytes on UART0 and UART1, with valid PINGs mixed in."""
    import serial

    sim = telehand.need_sim()
    dev = telehand_device
    rng = random.Random(11)
    host_before = dev.stats(m.Port.HOST)
    twin_before = dev.stats(m.Port.TWIN)
    twin_port = serial.serial_for_url(sim.uart1, baudrate=1_000_000, timeout=0.01)
    sent_host = bytearray()
    sent_twin = bytearray()
    first = dev.wait_for(m.Sliders, timeout=5.0)
    frames_first = dev.link.streams["SLIDERS"].frames
    t_start = sim.time_us()
    pings = 0
    iterations = 0
    try:
        while sim.time_us() - t_start < 10_000_000:
            iterations += 1
            # Up to 120 bytes of junk per port per round, a round being >= 10 ms: at most an
            # eighth of each link. Line-rate bursts longer than the 256-byte receive ring
            # overflow it while SLIDERS streams at 1 kHz (that loss is counted in
            # STATS.rx_lost, but it would make this exact accounting impossible).
            for _ in range(1):
                host_junk = _mutations(rng)[:120]
                twin_junk = _mutations(rng)[:120]
                dev.send_raw(host_junk)
                sent_host += host_junk
                twin_port.write(twin_junk)
                sent_twin += twin_junk
            twin_port.read(twin_port.in_waiting)
            if iterations % 3 == 0:
                # Terminate whatever junk is pending so the PING is a frame of its own.
                dev.send_raw(b"\x00")
                sent_host += b"\x00"
                dev.ping()
                pings += 1
            telehand.wait_sim_us(10_000)
        # Close any frame the junk left open, then let everything drain.
        dev.send_raw(b"\x00")
        sent_host += b"\x00"
        twin_port.write(b"\x00")
        sent_twin += b"\x00"
        telehand.wait_sim_us(50_000)
    finally:
        twin_port.close()
    last = dev.wait_for(m.Sliders, timeout=5.0)
    frames_last = dev.link.streams["SLIDERS"].frames
    host_after = dev.stats(m.Port.HOST)
    twin_after = dev.stats(m.Port.TWIN)

    # No reset: MCU time kept running and the board's sequence numbers never restarted.
    assert dev.link.seq_restarts == 0
    assert host_after.uptime_us > host_before.uptime_us + 9_000_000
    # The stream kept its rate: frames received per MCU second between two SLIDERS frames.
    span_s = (last.mcu_time_us - first.mcu_time_us) / 1e6
    assert span_s > 9.5
    rate = (frames_last - frames_first) / span_s
    nominal = m.PARAMS[int(m.ParamId.SLIDERS_HZ)].default
    assert rate == pytest.approx(nominal, rel=0.05), f"SLIDERS at {rate:.1f} Hz under fuzzing"
    assert host_after.tx_dropped == host_before.tx_dropped
    assert pings > 10, f"only {pings} PINGs in {iterations} rounds"

    # Every rejected frame is accounted for: the firmware's counters moved exactly as the
    # reference decoder says the bytes we sent require.
    for sent, before, after in ((sent_host, host_before, host_after), (sent_twin, twin_before, twin_after)):
        ref = StreamDecoder()
        ref.feed(bytes(sent))
        for name in ("short", "too_long", "cobs", "crc", "version", "unknown_id", "length"):
            got = getattr(after, f"err_{name}") - getattr(before, f"err_{name}")
            want = getattr(ref.counters, name)
            assert got == want, f"err_{name}: board counted {got}, the bytes sent make {want}"
        assert after.rx_lost == before.rx_lost, "bytes were lost before decoding"
        assert after.rx_bytes - before.rx_bytes >= len(sent)
