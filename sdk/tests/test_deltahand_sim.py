"""The virtual DeltaHand harness (firmware/sim/deltahand/deltahand_sim) itself.

These tests check the harness: its ports, simulated time, control commands, the
motor checker's counters and the storage file. The firmware's behaviour (step
response, watchdog, faults) is tested elsewhere. They need deltahand_sim from the
native build: `make native` ($TILDE_DELTAHAND_SIM overrides). A missing binary fails
the tests; they never skip. Most runs are lockstep, so the time checks are exact.
"""

from __future__ import annotations

import itertools
import socket
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from tilde_sdk.link.device import Device
from tilde_sdk.protocol import PROTOCOL_VERSION, SCHEMA_HASH, Message, StreamDecoder, encode
from tilde_sdk.protocol import messages as m
from tilde_sdk.sim import SimError, VirtualDeltaHand, find_deltahand_binary

TWIN_FRAME_NS = 5000  # 10 bits at 2 Mbaud
KP_DEFAULT = m.PARAMS[m.ParamId.KP].default_for(3)


@pytest.fixture(scope="session")
def binary() -> Path:
    try:
        return find_deltahand_binary()
    except FileNotFoundError as exc:
        pytest.fail(str(exc), pytrace=False)


@pytest.fixture
def hand(binary: Path, tmp_path: Path) -> Iterator[VirtualDeltaHand]:
    with VirtualDeltaHand(
        binary=binary, mode="lockstep", storage=tmp_path / "config.bin", trace=tmp_path / "trace.txt", seed=5
    ) as sim:
        yield sim
    assert sim.returncode == 0, f"deltahand_sim exited with {sim.returncode}; log: {sim.log_path}"


class Link:
    """One serial link of the board (a pty or a TCP port), stepped in lockstep."""

    def __init__(self, hand: VirtualDeltaHand, port: Any) -> None:
        self.hand = hand
        self.port = port
        self.decoder = StreamDecoder()
        self.seq = 0
        self.received: list[Message] = []

    def send(self, msg: Message) -> None:
        self.seq = (self.seq + 1) & 0xFFFF
        self.port.write(encode(msg, self.seq))

    def poll(self) -> None:
        self.received += [p.message for p in self.decoder.feed(self.port.read(1 << 20))]

    def until(self, want: Callable[[Message], bool], *, step_us: int = 1000, budget_us: int = 200_000) -> Message:
        """Run until a message `want` accepts arrived; return it (and drop what came before)."""
        spent = 0
        while True:
            self.poll()
            for i, msg in enumerate(self.received):
                if want(msg):
                    del self.received[: i + 1]
                    return msg
            if spent >= budget_us:
                kinds = [type(x).__name__ for x in self.received[-10:]]
                raise AssertionError(f"nothing wanted within {budget_us} us; got {kinds}")
            self.hand.run_us(step_us)
            spent += step_us
            time.sleep(0.001)  # the pty hands bytes over asynchronously

    def request(self, msg: Message, want: Callable[[Message], bool]) -> Message:
        """Sends `msg`; returns the reply `want` accepts that names it (its request_seq)."""
        self.send(msg)
        seq = self.seq
        return self.until(lambda x: want(x) and getattr(x, "request_seq", None) == seq)


def host_link(hand: VirtualDeltaHand) -> Link:
    return Link(hand, hand.open_serial("host", timeout=0))


def is_ack(request_id: int) -> Callable[[Message], bool]:
    return lambda x: isinstance(x, m.Ack | m.Nack) and x.request_id == request_id


def hello(link: Link) -> m.Info:
    info = link.request(m.Hello(PROTOCOL_VERSION, SCHEMA_HASH), lambda x: isinstance(x, m.Info))
    assert isinstance(info, m.Info)
    return info


def trace_events(path: Path) -> list[list[str]]:
    return [line.split() for line in path.read_text().splitlines()]


def test_banner_ports_and_handshake_over_the_host_pty(hand: VirtualDeltaHand, tmp_path: Path) -> None:
    assert Path(hand.host).exists() and Path(hand.twin).exists()
    assert hand.host != hand.twin
    assert hand.control_address[0] == "127.0.0.1"
    info = hello(host_link(hand))
    assert info.board_kind == m.BoardKind.VIRTUAL_DELTAHAND
    assert info.n_joints == 12
    assert info.capabilities & m.Capability.VIRTUAL and info.capabilities & m.Capability.PERSISTENT_CONFIG
    assert bytes(info.board_uid[:3]) == b"VDH"
    hand.run_us(20_000)
    s = hand.stats()
    assert s.host_rx > 0 and s.host_tx > 0 and s.mode == "lockstep"
    assert s.control_steps > 0 and s.checker_commands > 0 and s.checker_violations == 0
    assert s.checker_first == "none"
    for key in ("i2c_busy_us", "i2c_transactions", "twin_rx", "twin_tx", "speed", "fault_flags"):
        assert key in s.raw


def test_tcp_ports(binary: Path) -> None:
    with VirtualDeltaHand(binary=binary, mode="lockstep", host="tcp:0", twin="tcp:0") as hand:
        assert hand.host.startswith("socket://127.0.0.1:") and hand.twin.startswith("socket://127.0.0.1:")
        port = hand.open_serial("host", timeout=0)
        assert hello(Link(hand, port)).board_kind == m.BoardKind.VIRTUAL_DELTAHAND
        port.close()
        twin_addr = hand.twin[len("socket://") :].rpartition(":")
        with socket.create_connection((twin_addr[0], int(twin_addr[2])), timeout=5):
            hand.run_us(1000)
    assert hand.returncode == 0


def test_lockstep_time_is_exact(hand: VirtualDeltaHand) -> None:
    t0, board0 = hand.time()
    assert t0 == 0
    assert board0 > 0  # the boot's bus traffic (motor wings set up) is on the board's clock
    assert hand.run_us(12345) == 12345
    for _ in range(100):
        hand.run_us(7)
    assert hand.time_us() == 12345 + 700
    t, board_ns = hand.time()
    assert board_ns >= t * 1000
    time.sleep(0.2)  # no run, no time
    assert hand.time_us() == 12345 + 700
    assert hand.reset() == 12345 + 700  # a power cycle does not move the clock
    assert hand.run_us(100_000) == 12345 + 700 + 100_000
    s = hand.stats()
    assert s.sim_us == 113_045 and s.board_us >= s.sim_us and s.resets == 1
    # 250 Hz control loop: the firmware's steps since the reset follow simulated time.
    assert 20 <= s.control_steps <= 26


def test_pos_follows_the_motor_drive(hand: VirtualDeltaHand) -> None:
    assert hand.positions_um() == [10_000] * 12  # --start-um default
    assert hand.drives() == [0] * 12
    link = host_link(hand)
    hand.run_us(20_000)  # POSITION needs positions: the first control cycles
    ack = link.request(m.SetMode(m.Mode.POSITION), is_ack(m.SetMode.ID))
    assert isinstance(ack, m.Ack)
    targets = [14_000, 6_000] * 6
    seen_drive = [0] * 12
    for _ in range(100):  # 0.5 s of 200 Hz targets, well inside the watchdog
        link.send(m.SetTargets(tuple(targets)))
        hand.run_us(5000)
        seen_drive = [d if abs(d) > abs(s) else s for d, s in zip(hand.drives(), seen_drive, strict=True)]
    pos = hand.positions_um()
    for j in range(12):
        assert (pos[j] > 13_000) if targets[j] > 10_000 else (pos[j] < 7_000), (j, pos)
        assert (seen_drive[j] > 500) if targets[j] > 10_000 else (seen_drive[j] < -500), (j, seen_drive)
    # The firmware reads what the plants say (ADS1015 counts of 12 um).
    link.poll()
    link.received.clear()
    state = link.until(lambda x: isinstance(x, m.JointState))
    assert isinstance(state, m.JointState)
    now = hand.positions_um()
    assert all(abs(a - b) < 300 for a, b in zip(state.position_um, now, strict=True)), (state.position_um, now)
    s = hand.stats()
    assert s.checker_commands >= 100 and s.checker_violations == 0
    assert int(s.raw["targets"]) == 100


def test_control_commands(hand: VirtualDeltaHand, tmp_path: Path) -> None:
    link = host_link(hand)

    def reading(joint: int) -> int:
        link.received.clear()
        msg = link.until(lambda x: isinstance(x, m.JointState))
        assert isinstance(msg, m.JointState)
        return int(msg.position_um[joint])

    hand.place(2, 4321)
    assert hand.positions_um()[2] == 4321
    hand.run_us(10_000)
    assert abs(reading(2) - 4321) <= 30

    assert hand.wipers_mv()[7] == 1667  # 10 mm / 6 V per mm
    hand.pot_open(7)  # 5 V: beyond the ADS1015's full scale
    assert hand.wipers_mv()[7] == 5000
    hand.pot_open(7, mv=0)
    assert hand.wipers_mv()[7] == 0
    hand.pot_ok(7)
    assert hand.wipers_mv()[7] == 1667

    before = int(hand.stats().raw["i2c_errors"])
    hand.adc_absent(1)
    hand.run_us(20_000)
    during = int(hand.stats().raw["i2c_errors"])
    assert during > before
    hand.adc_present(1)
    hand.run_us(20_000)
    after = int(hand.stats().raw["i2c_errors"])
    hand.run_us(20_000)
    assert int(hand.stats().raw["i2c_errors"]) == after  # answering again

    # A motor wing's supply off: found by the firmware's MODE1 check (each wing every
    # 48 ms) and retried every 100 ms; on again, set up from its power-on state.
    lost = 1 << int(m.FaultCode.MOTOR_BOARD_LOST)
    hand.motor_off(2)
    hand.run_us(60_000)
    s = hand.stats()
    assert s.raw["motors_down"] == "4" and s.fault_flags & lost
    assert int(s.raw["i2c_errors"]) > after
    hand.motor_on(2)
    hand.run_us(150_000)
    s = hand.stats()
    assert s.raw["motors_down"] == "0" and s.fault_flags & lost  # latched until cleared
    hand.run_us(20_000)
    assert hand.stats().raw["i2c_errors"] == s.raw["i2c_errors"]

    # block/unblock and load only shape the plants; their effect on a driven joint is
    # the firmware's business (stall tests). Here: accepted, traced, and bad input refused.
    hand.block(3, 12_000)
    hand.load(5, 2.5, rest_um=1000)
    hand.unblock(3)
    hand.command("load 5 0")
    for bad in (
        "block 12 1000",
        "block 0 30000",
        "unblock",
        "load 0 -1",
        "pot open 12",
        "pot maybe 1",
        "adc absent 3",
        "adc gone 0",
        "motor absent 0x63",
        "motor gone 0",
        "adc off 0",
        "place 0 -5",
        "run x",
        "time 5",
        "frobnicate",
    ):
        with pytest.raises(SimError, match="err"):
            hand.command(bad)
    assert hand.command("help").startswith("ok ")
    hand.command("time")  # flushes the trace
    events = trace_events(tmp_path / "trace.txt")
    ctl = [" ".join(e[1:]) for e in events if e[1] == "ctl"]
    assert ctl[:4] == ["ctl place 2 4321", "ctl pot open 7 5000", "ctl pot open 7 0", "ctl pot ok 7"]
    assert "ctl block 3 12000" in ctl and "ctl adc absent 1" in ctl
    assert "ctl motor off 2" in ctl and "ctl motor on 2" in ctl


def test_motor_checker_counts_every_command(hand: VirtualDeltaHand) -> None:
    hand.run_us(100_000)
    s = hand.stats()
    # One command per control step, plus the one begin() writes (motors coasting).
    assert s.checker_commands == s.control_steps + 1
    assert s.checker_violations == 0 and s.checker_first == "none"


def test_storage_persists_across_reset_and_restart(binary: Path, tmp_path: Path) -> None:
    store = tmp_path / "config.bin"
    # Realtime, so the SDK's own Device (a reader thread, timeouts) talks to it as to a board.
    with VirtualDeltaHand(binary=binary, mode="realtime", storage=store) as hand:
        with Device(hand.host, timeout=1.0) as dh:
            assert dh.info is not None and dh.info.board_kind == m.BoardKind.VIRTUAL_DELTAHAND
            assert dh.get_param("KP", 3) == KP_DEFAULT
            assert dh.set_param("KP", 555, 3) == 555
            dh.store_config()
        assert store.stat().st_size == 4096
        assert hand.stats().raw["storage_writes"] != "0"
        hand.reset()
        with Device(hand.host, timeout=1.0) as dh:
            assert dh.get_param("KP", 3) == 555
            assert dh.get_param("KP", 2) == KP_DEFAULT
    assert hand.returncode == 0
    with VirtualDeltaHand(binary=binary, mode="realtime", storage=store) as again, Device(again.host) as dh:
        assert dh.get_param("KP", 3) == 555
        assert dh.info is not None and not dh.info.status & m.Status.CALIBRATION_DEFAULTS


def test_twin_bytes_arrive_at_wire_speed(hand: VirtualDeltaHand, tmp_path: Path) -> None:
    host = host_link(hand)
    hand.run_us(20_000)  # TWIN needs positions: the first control cycles
    v = host.request(m.ConfigSet(m.ParamId.TWIN_ENABLE, 0, 1), lambda x: isinstance(x, m.ConfigValue | m.Nack))
    assert isinstance(v, m.ConfigValue) and v.value == 1
    twin = Link(hand, hand.open_serial("twin", timeout=0))
    frames = 20
    for _ in range(frames):
        twin.send(m.SetTargets((10_000,) * 12))  # all at once: the wire spaces them
    for _ in range(20):
        hand.run_us(1000)
        time.sleep(0.001)
    s = hand.stats()
    frame_bytes = len(encode(m.SetTargets((10_000,) * 12), 1))
    assert s.twin_rx == frames * frame_bytes and s.twin_rx_lost == 0
    events = trace_events(tmp_path / "trace.txt")
    stamps = [int(e[0]) for e in events if e[1] == "rx1"]
    assert len(stamps) == frames * frame_bytes
    # 2 Mbaud, 10 bits a byte: 5 us apart, never closer (trace stamps are whole us).
    gaps = [b - a for a, b in itertools.pairwise(stamps)]
    assert min(gaps) >= 4 and sum(gaps) >= (len(stamps) - 1) * TWIN_FRAME_NS // 1000
    twin_targets = [e for e in events if e[1:3] == ["targets", "twin"]]
    assert len(twin_targets) == frames


def test_trace_and_exit(binary: Path, tmp_path: Path) -> None:
    trace = tmp_path / "t.txt"
    # Real time, so the harness is still up when the wrapper connects to it (in fast mode
    # 0.2 simulated s can be over before a loaded host gets there).
    with VirtualDeltaHand(binary=binary, mode="realtime", trace=trace, seconds=0.2) as hand:
        deadline = time.monotonic() + 10
        while hand.alive and time.monotonic() < deadline:
            time.sleep(0.01)
        assert not hand.alive
    assert hand.returncode == 0
    events = trace_events(trace)
    assert events[0][1] == "start" and events[-1][1] == "end"
    steps = [int(e[2]) for e in events if e[1] == "step"]
    assert 45 <= len(steps) <= 51  # 250 Hz for 0.2 s
    assert all(b - a == 4000 for a, b in itertools.pairwise(steps))  # cycle starts, 4 ms apart
