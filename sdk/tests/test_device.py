"""The device core against a scripted board on a real pty: handshake, requests,
precise exceptions, streams, clock sync."""

from __future__ import annotations

import os
import struct
import time
from collections.abc import Iterator

import pytest
from pty_board import PtyBoard

from tilde_sdk.errors import DeviceTimeoutError, DisconnectedError, NackError, ProtocolMismatchError
from tilde_sdk.link.clock import ClockSync
from tilde_sdk.link.device import Device
from tilde_sdk.protocol import Message, encode_payload
from tilde_sdk.protocol import messages as m

OLD_HASH = 0x6CE6CF0B  # the last schema before replies carried request_seq


class FakeBoard(PtyBoard):
    """Answers like a TeleHand on the master side of a pty; its MCU clock runs 100 ppm fast."""

    def __init__(self, schema_hash: int = m.SCHEMA_HASH) -> None:
        info = m.Info(
            0,
            int(m.BoardKind.TELEHAND),
            0,
            2,
            0,
            m.PROTOCOL_VERSION,
            schema_hash,
            (1,) * 16,
            int(m.Capability.SLIDERS),
            0,
            12,
        )
        super().__init__(info, clock_scale=1.0001)
        self.stream = False
        self.next_stream = self.t0

    def handle(self, msg: Message, seq: int) -> None:
        if isinstance(msg, m.ConfigGet):
            if msg.param in m.PARAMS:
                self.send(m.ConfigValue(seq, msg.param, msg.index, 42))
            else:
                self.send(m.Nack(msg.ID, seq, int(m.Error.UNKNOWN_PARAM), msg.param))
        elif isinstance(msg, m.SetMode):
            self.send(m.Ack(msg.ID, seq))
            self.stream = msg.mode == int(m.Mode.TWIN)
        else:  # HELLO, PING; STATS_GET: deliberately never answered
            super().handle(msg, seq)

    def tick(self, now: float) -> None:
        if self.stream and now >= self.next_stream:
            self.send(m.Sliders(self.mcu_us(), (500,) * 12, (10000,) * 12, 0))
            self.next_stream += 0.002


@pytest.fixture
def board() -> Iterator[FakeBoard]:
    b = FakeBoard()
    b.start()
    yield b
    if not b.stop.is_set():
        b.close()


def test_handshake_and_requests(board: FakeBoard) -> None:
    with Device(board.port, timeout=0.3, retries=1) as dev:
        assert dev.info is not None and dev.info.board_kind == m.BoardKind.TELEHAND
        assert dev.get_param("CAL_RAW_MIN", index=2) == 42
        rtt, pong = dev.ping()
        assert 0 < rtt < 0.5 and pong.mcu_rx_us > 0
        dev.set_mode(m.Mode.TWIN)


def test_precise_errors(board: FakeBoard) -> None:
    with Device(board.port, timeout=0.2, retries=1) as dev:
        with pytest.raises(NackError) as nack:
            dev.request(m.ConfigGet(999, 0), m.ConfigValue)
        assert nack.value.code == m.Error.UNKNOWN_PARAM and nack.value.detail == 999
        with pytest.raises(DeviceTimeoutError, match=r"STATS_GET within 0.200 s \(2 attempt"):
            dev.stats()
        with pytest.raises(ValueError, match=r"CAL_RAW_MAX = 5000 outside \[0, 1023\] counts"):
            dev.set_param("CAL_RAW_MAX", 5000, index=0)
        with pytest.raises(ValueError, match="unknown parameter 'NOPE'"):
            dev.get_param("NOPE")
        board.close()
        with pytest.raises(DisconnectedError):
            for _ in range(50):
                dev.ping()
                time.sleep(0.02)


def test_schema_mismatch_is_refused() -> None:
    b = FakeBoard(schema_hash=0xDEADBEEF)
    b.start()
    try:
        with pytest.raises(ProtocolMismatchError, match="0xDEADBEEF"):
            Device(b.port, timeout=0.3)
    finally:
        b.close()


class OldBoard(FakeBoard):
    """A build from before request_seq: its 32-byte INFO, board_kind first, is another
    length than this SDK's, so the decoder rejects it."""

    def handle(self, msg: Message, seq: int) -> None:
        if isinstance(msg, m.Hello):
            old = struct.pack("<BBBBBI16BIHB", int(m.BoardKind.TELEHAND), 0, 2, 0, 1, OLD_HASH, *(1,) * 16, 2, 0, 12)
            os.write(self.master, encode_payload(m.Info.ID, self.seq, old))
        else:
            super().handle(msg, seq)


def test_an_old_build_is_refused_by_name_though_its_info_does_not_decode() -> None:
    b = OldBoard()
    b.start()
    try:
        with pytest.raises(ProtocolMismatchError) as err:
            Device(b.port, timeout=0.2, retries=0)
        text = str(err.value)
        assert f"0x{OLD_HASH:08X}" in text and f"0x{m.SCHEMA_HASH:08X}" in text and "TELEHAND" in text
        with Device(b.port, handshake=False, timeout=0.2, retries=0) as dev:  # what `tilde info` shows
            info = dev.read_info()
        assert (info.schema_hash, info.fw_minor, info.board_uid, info.n_joints) == (OLD_HASH, 2, (1,) * 16, 12)
        assert dev.decoder.counters.length >= 1
    finally:
        b.close()


def test_streams_stats_and_clock_sync(board: FakeBoard) -> None:
    with Device(board.port, timeout=0.3) as dev:
        dev.set_mode(m.Mode.TWIN)
        seen = []
        unsubscribe = dev.subscribe(m.Sliders, lambda rec: seen.append(rec.seq))
        frames = [s for _, s in zip(range(20), dev.stream(m.Sliders, timeout=1.0), strict=False)]
        unsubscribe()
        assert len(frames) == 20 and frames[-1].joint_um == (10000,) * 12
        assert dev.latest(m.Sliders) is not None
        assert dev.link.lost == 0 and dev.link.streams["SLIDERS"].rate_hz > 100
        assert seen
        for _ in range(20):
            dev.ping()
            time.sleep(0.03)
        clock = dev.clock
        assert clock.valid
        # The fake's MCU clock runs 100 ppm fast (host seconds per MCU us 100 ppm below
        # 1e-6); over 0.6 s the RTT jitter bounds the estimate to a few hundred ppm.
        assert abs(clock.drift_ppm + 100) < 600
        mid = dev.latest_received(m.Sliders)
        assert mid is not None
        assert abs(clock.to_host(mid.message.mcu_time_us) - mid.host_time) < 0.01  # type: ignore[attr-defined]


def test_clock_sync_unwraps_and_fits_drift() -> None:
    c = ClockSync(keep=16)
    base = (1 << 32) - 5_000_000
    for k in range(16):
        host = 100.0 + k * 0.5
        mcu = (base + int(k * 0.5e6 * 1.00005)) & 0xFFFFFFFF  # wraps half way through
        c.add(host - 0.0001, host + 0.0001, mcu)
    assert c.drift_ppm == pytest.approx(-50, abs=1)
    assert c.to_host((base + int(3.0e6 * 1.00005)) & 0xFFFFFFFF) == pytest.approx(103.0, abs=1e-4)
