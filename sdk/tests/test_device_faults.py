"""The device core when things go wrong: NACK BUSY retried, faults as exceptions,
callbacks that raise, a board killed mid-stream, reconnects (TCP on a fixed port and a
pty found again through the registry), and byte corruption counted exactly.

The virtual DeltaHand runs in realtime here (the SDK's threads and timeouts talk to it
as to a board); nothing asserts a tight rate, only bounds that hold under load."""

from __future__ import annotations

import os
import signal
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from pty_board import PtyBoard

from tilde_sdk.errors import FAULT_REASONS, DisconnectedError, FaultError, NackError, WriteTimeoutError
from tilde_sdk.link.device import Device
from tilde_sdk.link.subscriptions import Received
from tilde_sdk.protocol import Message
from tilde_sdk.protocol import messages as m
from tilde_sdk.sim import VirtualDeltaHand, find_deltahand_binary
from tilde_sdk.sim.corrupting_proxy import CorruptingProxy


@pytest.fixture(scope="module")
def binary() -> Path:
    try:
        return find_deltahand_binary()
    except FileNotFoundError as exc:
        pytest.fail(str(exc), pytrace=False)


@pytest.fixture(autouse=True)
def registry_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Our own registry, so other sessions' virtual boards are not seen."""
    d = tmp_path / "registry"
    monkeypatch.setenv("TILDE_REGISTRY_DIR", str(d))
    return d


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def kill_hard(sim: VirtualDeltaHand) -> None:
    os.kill(sim.pid, signal.SIGKILL)


class ScriptedBoard(PtyBoard):
    """A board on a pty that answers HELLO, PING, SET_MODE (BUSY the first `busy` times) and
    streams SLIDERS when asked (SET_MODE TWIN)."""

    def __init__(self, busy: int = 0) -> None:
        super().__init__(
            m.Info(0, int(m.BoardKind.DELTAHAND), 0, 1, 0, m.PROTOCOL_VERSION, m.SCHEMA_HASH, (3,) * 16, 1, 0, 12)
        )
        self.busy = busy
        self.busy_sent = 0
        self.streaming = False
        self.next_frame = self.t0

    def handle(self, msg: Message, seq: int) -> None:
        if isinstance(msg, m.Ping):
            self.send(m.Pong(seq, msg.token, msg.host_time_us, 1, 1))
        elif isinstance(msg, m.SetMode):
            if self.busy_sent < self.busy:
                self.busy_sent += 1
                self.send(m.Nack(msg.ID, seq, int(m.Error.BUSY), msg.mode))
            else:
                self.send(m.Ack(msg.ID, seq))
                self.streaming = msg.mode == int(m.Mode.TWIN)
        else:  # HELLO
            super().handle(msg, seq)

    def tick(self, now: float) -> None:
        if self.streaming and now >= self.next_frame:
            self.send(m.Sliders(self.mcu_us(now), (1,) * 12, (2,) * 12, 0))
            self.next_frame = now + 0.002


@pytest.fixture
def scripted() -> Iterator[ScriptedBoard]:
    b = ScriptedBoard(busy=3)
    b.start()
    yield b
    b.close()


def test_busy_is_retried_with_a_bounded_backoff(scripted: ScriptedBoard) -> None:
    with Device(scripted.port, timeout=0.5, reconnect=False) as dev:
        t0 = time.monotonic()
        dev.set_mode(m.Mode.POSITION)  # BUSY, BUSY, BUSY, then ACK
        assert time.monotonic() - t0 < 0.5
        assert scripted.busy_sent == 3
        assert dev.link_stats().busy_retries == 3


def test_busy_gives_up_after_busy_timeout() -> None:
    b = ScriptedBoard(busy=1_000_000)
    b.start()
    try:
        with Device(b.port, timeout=0.5, busy_timeout=0.15, reconnect=False) as dev:
            t0 = time.monotonic()
            with pytest.raises(NackError) as err:
                dev.set_mode(m.Mode.POSITION)
            spent = time.monotonic() - t0
            assert err.value.busy and err.value.code == m.Error.BUSY
            assert err.value.attempts > 2 and "attempts" in str(err.value)
            assert 0.1 <= spent < 1.0, spent
        with Device(b.port, timeout=0.5, busy_timeout=0, reconnect=False) as dev:
            with pytest.raises(NackError) as err:
                dev.set_mode(m.Mode.POSITION)
            assert err.value.attempts == 1
    finally:
        b.close()


def test_fault_error_carries_code_joint_detail_and_reason() -> None:
    e = FaultError.from_fault(m.Fault(123, int(m.FaultCode.STALL), 4, 987, 1 << int(m.FaultCode.STALL)))
    assert e.code == m.FaultCode.STALL and e.joint == 4 and e.detail == 987 and e.mcu_time_us == 123
    assert "STALL on joint 4" in str(e) and "without moving" in e.reason
    assert FaultError.flags_to_codes(e.fault_flags) == [m.FaultCode.STALL]
    e2 = FaultError(m.FaultCode.ESTOP, 255)
    assert e2.joint is None and str(e2).startswith("ESTOP: emergency stop")
    lost = FaultError(m.FaultCode.MOTOR_BOARD_LOST, 255, 0x61 + 256 * 0x11)
    assert lost.joint is None and "motor board 0x61: MODE1 read 0x11" in str(lost)
    assert "no transfer (I2C status 1)" in str(FaultError(m.FaultCode.MOTOR_BOARD_LOST, 255, 0x62 + 65536))
    assert all(code in FAULT_REASONS for code in m.FaultCode)  # every code has its words
    e3 = FaultError(77, reason="a new fault")
    assert e3.code == 77 and "fault 77: a new fault" in str(e3)
    with pytest.raises(FaultError):
        raise FaultError(m.FaultCode.WATCHDOG)


def test_a_raising_callback_does_not_kill_the_link(scripted: ScriptedBoard) -> None:
    with Device(scripted.port, timeout=0.5, reconnect=False) as dev:
        good: list[Received] = []

        def bad(_: Received) -> None:
            raise RuntimeError("user bug")

        dev.subscribe(m.Sliders, bad)
        dev.subscribe(m.Sliders, good.append)
        dev.set_mode(m.Mode.TWIN)
        frames = [s for _, s in zip(range(20), dev.stream(m.Sliders), strict=False)]
        assert len(frames) == 20 and len(good) >= 20
        st = dev.link_stats()
        assert st.callback_errors >= 20 and st.connected
        assert st.streams["SLIDERS"].frames >= 20 and st.streams["SLIDERS"].board_rate_hz > 0
        dev.ping()


def test_killed_board_raises_promptly_in_blocked_calls_and_streams(binary: Path, tmp_path: Path) -> None:
    sim = VirtualDeltaHand(binary=binary, mode="realtime", seed=1, log=tmp_path / "sim.log")
    try:
        dev = Device(sim.host, timeout=2.0)
        downs: list[DisconnectedError] = []
        dev.on_disconnect(downs.append)
        outcome: dict[str, BaseException | float] = {}

        def blocked() -> None:
            t = time.monotonic()
            try:  # answered by PONG, not the STATS it waits for: blocks for the full 30 s
                dev.request(m.Ping(1, 0), m.Stats, timeout=30.0, retries=0)
            except BaseException as exc:
                outcome["request"] = exc
            outcome["request_s"] = time.monotonic() - t

        th = threading.Thread(target=blocked)
        th.start()
        n = 0
        t_kill = 0.0
        with pytest.raises(DisconnectedError):
            for _ in dev.stream(m.JointState, timeout=30.0):
                n += 1
                if n == 50:
                    t_kill = time.monotonic()
                    kill_hard(sim)
        stream_s = time.monotonic() - t_kill
        th.join(timeout=10)
        assert not th.is_alive()
        assert isinstance(outcome["request"], DisconnectedError)
        assert stream_s < 1.0, stream_s
        assert isinstance(outcome["request_s"], float) and outcome["request_s"] < 30.0
        assert downs and not dev.connected
        with pytest.raises(DisconnectedError):
            dev.ping()
        st = dev.link_stats()
        assert st.disconnects == 1 and st.reconnects == 0 and not st.connected
        # The pty is gone for good: the supervisor never finds it again.
        time.sleep(0.3)
        assert not dev.connected
        dev.close()
    finally:
        sim.close()


def _reconnect_round(
    dev: Device, binary: Path, host: str, tmp_path: Path, name: str, seed: int = 1
) -> tuple[VirtualDeltaHand, float]:
    """Kill the board, start it again; return the new board and the reconnect time (s)."""
    up = threading.Event()
    down = threading.Event()
    t_up: list[float] = []
    un1 = dev.on_disconnect(lambda _: down.set())

    def back(_: m.Info | None) -> None:
        t_up.append(time.monotonic())
        up.set()

    un2 = dev.on_reconnect(back)
    try:
        sim = VirtualDeltaHand(binary=binary, mode="realtime", host=host, seed=seed, log=tmp_path / name)
        t_ready = time.monotonic()  # the new board printed READY: its ports exist
        if not up.wait(10.0):
            sim.close()
            raise AssertionError(f"no reconnect within 10 s: {dev.link_stats().render()}")
        return sim, t_up[0] - t_ready
    finally:
        un1()
        un2()


def test_reconnect_over_tcp_on_the_same_port_within_2_s(binary: Path, tmp_path: Path) -> None:
    port = free_tcp_port()
    host = f"tcp:{port}"
    sim = VirtualDeltaHand(binary=binary, mode="realtime", host=host, seed=1, log=tmp_path / "a.log")
    sims = [sim]
    try:
        got: list[int] = []
        with Device(sim.host, timeout=1.0) as dev:
            assert dev.url == f"socket://127.0.0.1:{port}"
            dev.subscribe(m.JointState, lambda r: got.append(r.seq))
            dev.wait_for(m.JointState, timeout=5.0)
            down = threading.Event()
            dev.on_disconnect(lambda _: down.set())
            t_kill = time.monotonic()
            kill_hard(sim)
            assert down.wait(2.0), "the disconnect was not noticed"
            noticed = time.monotonic() - t_kill
            assert not dev.connected
            with pytest.raises(DisconnectedError, match="reconnecting"):
                dev.ping()
            time.sleep(0.5)  # the board stays away for a while
            before = len(got)
            sim2, took = _reconnect_round(dev, binary, host, tmp_path, "b.log")
            sims.append(sim2)
            print(
                f"\nTCP reconnect: disconnect noticed in {noticed * 1e3:.0f} ms; back {took * 1e3:.0f} ms after READY"
            )
            assert took < 2.0, took
            assert dev.link_stats().connected and dev.info is not None
            dev.ping()
            dev.wait_for(m.JointState, timeout=5.0)
            deadline = time.monotonic() + 5.0
            while len(got) < before + 20 and time.monotonic() < deadline:
                time.sleep(0.01)
            assert len(got) >= before + 20, "the subscription did not survive the reconnect"
            st = dev.link_stats()
            assert st.disconnects == 1 and st.reconnects == 1 and st.connects == 2 and st.connected
            assert 0.5 < st.last_downtime_s < 10.0
            assert "reconnects 1" in st.render()
    finally:
        for s in sims:
            s.close()


def test_reconnect_finds_a_new_pty_through_the_registry(binary: Path, tmp_path: Path) -> None:
    sim = VirtualDeltaHand(binary=binary, mode="realtime", seed=1, log=tmp_path / "a.log")
    sims = [sim]
    try:
        with Device("virtual:deltahand", timeout=1.0) as dev:
            assert dev.url == sim.host
            dev.wait_for(m.JointState, timeout=5.0)
            down = threading.Event()
            dev.on_disconnect(lambda _: down.set())
            kill_hard(sim)
            assert down.wait(2.0)
            sim2, took = _reconnect_round(dev, binary, "pty", tmp_path, "b.log")
            sims.append(sim2)
            print(f"\npty reconnect via virtual:deltahand: {took * 1e3:.0f} ms after READY")
            assert took < 2.0, took
            assert dev.url == sim2.host  # (the kernel may hand out the same pty number again)
            dev.ping()
            assert dev.link_stats().reconnects == 1
    finally:
        for s in sims:
            s.close()


def test_reconnect_refuses_another_board(binary: Path, tmp_path: Path) -> None:
    port = free_tcp_port()
    host = f"tcp:{port}"
    sim = VirtualDeltaHand(binary=binary, mode="realtime", host=host, seed=1, log=tmp_path / "a.log")
    sims = [sim]
    try:
        with Device(sim.host, timeout=0.5) as dev:
            kill_hard(sim)
            deadline = time.monotonic() + 3
            while dev.connected and time.monotonic() < deadline:
                time.sleep(0.01)
            other = VirtualDeltaHand(binary=binary, mode="realtime", host=host, seed=2, log=tmp_path / "b.log")
            sims.append(other)
            deadline = time.monotonic() + 5
            while time.monotonic() < deadline:
                try:
                    dev.ping()
                except DisconnectedError as exc:
                    if "another board" in str(exc):
                        break
                time.sleep(0.05)
            with pytest.raises(DisconnectedError, match="not reconnecting: another board"):
                dev.ping()
            assert dev.link_stats().reconnects == 0
    finally:
        for s in sims:
            s.close()


def test_corrupted_bytes_are_counted_exactly_and_never_delivered(binary: Path, tmp_path: Path) -> None:
    """>= 5 s of 250 Hz JOINT_STATE through a relay that flips bits (1e-3 per byte), drops
    bytes (1e-3 per byte) and inserts bytes (2e-4 per byte): the SDK's decode errors equal
    what the relay's books say (sim/corrupting_proxy.py), every delivered frame is an
    original, and the sequence gaps are exactly the originals that did not survive."""
    sim = VirtualDeltaHand(binary=binary, mode="realtime", host="tcp:0", seed=1, log=tmp_path / "sim.log")
    try:
        with CorruptingProxy(sim.host, flip_rate=1e-3, drop_rate=1e-3, insert_rate=2e-4, seed=5) as proxy:
            delivered: list[tuple[int, m.JointState]] = []
            with Device(proxy.url, timeout=0.5, retries=5, reconnect=False, handshake=False) as dev:

                def on_state(r: Received) -> None:
                    assert isinstance(r.message, m.JointState)
                    delivered.append((r.seq, r.message))

                dev.subscribe(m.JointState, on_state)
                dev.hello()  # through the corruption too (retried when the INFO is hit)
                deadline = time.monotonic() + 60.0
                while proxy.originals_of(m.JointState) < 5 * 250 + 10:  # >= 5 s of board time
                    assert time.monotonic() < deadline, "the board is too slow"
                    time.sleep(0.05)
                proxy.freeze()
                r = proxy.report()
                deadline = time.monotonic() + 10.0
                while dev.link_stats().bytes < r.bytes_out and time.monotonic() < deadline:
                    time.sleep(0.01)
                time.sleep(0.05)
                st = dev.link_stats()
                assert proxy.error is None
        print(f"\n{r.render()}\nSDK: {st.decode.errors} decode errors {st.decode.as_dict()}, lost {st.lost}")
        states = [msg for _, msg in r.originals if isinstance(msg, m.JointState)]
        span_s = (states[-1].mcu_time_us - states[0].mcu_time_us) / 1e6
        assert span_s >= 5.0 and len(states) >= 1250
        assert r.frames_damaged > 50 and r.events.get("drop", 0) > 20 and r.events.get("flip", 0) > 20
        # The counts, exactly.
        assert st.bytes == r.bytes_out
        assert st.decode.errors == r.expected_rejects, (st.decode.as_dict(), r)
        assert st.decode.frames == r.intact
        assert st.lost == r.expected_lost
        assert sum(s.lost for s in st.streams.values()) == st.lost  # each gap attributed to one stream
        assert st.seq_restarts == 0
        # Nothing corrupted reached the user: every delivered frame is an original, and the
        # delivered frames are exactly the intact originals, in order.
        assert r.clean_errors == 0 and len(r.originals) == r.frames

        def key(d: tuple[int, Message]) -> tuple[int, int, tuple[int, ...]]:
            return (d[0], d[1].ID, tuple(d[1].values()))

        originals = {key(d) for d in r.originals}
        assert delivered and all(key(d) in originals for d in delivered)
        # (The subscription starts a moment after the relay: the first frame or so may precede it.)
        expected = [d for d in r.expected_delivered() if isinstance(d[1], m.JointState)]
        assert len(expected) - len(delivered) <= 5
        assert delivered == expected[len(expected) - len(delivered) :]
    finally:
        sim.close()


def test_pyserial_urls_and_port_objects_work_too() -> None:
    import serial

    # loop:// echoes what is written: the device reads its own PING back as a frame.
    with Device("loop://", handshake=False) as dev:
        assert dev.reconnect  # a name: reopened after a disconnect
        dev.send(m.Ping(7, 0))
        got = dev.wait_for(m.Ping, timeout=2.0)
        assert got.token == 7 and dev.link_stats().streams["PING"].frames == 1
    port = serial.serial_for_url("loop://", timeout=0.02)
    with Device(port, handshake=False) as dev:
        assert not dev.reconnect  # an object the caller opened: not ours to reopen
        dev.send_raw(b"\x01\x02\x00")  # one rejected segment (COBS)
        deadline = time.monotonic() + 2
        while dev.link_stats().decode.errors == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
        st = dev.link_stats()
        assert st.decode.cobs + st.decode.short == 1 and st.tx_bytes == 3


def test_a_board_that_does_not_read_times_the_write_out_but_keeps_the_link() -> None:
    master, slave = os.openpty()  # nobody reads the master side: the pty buffer fills
    try:
        with Device(os.ttyname(slave), handshake=False, reconnect=False) as dev:
            t0 = time.monotonic()
            with pytest.raises(WriteTimeoutError, match="not reading"):
                dev.send_raw(b"\x55" * (1 << 20))
            assert 0.5 < time.monotonic() - t0 < 5.0
            assert dev.connected and dev.link_stats().disconnects == 0
    finally:
        os.close(master)
        os.close(slave)
