"""Conformance: the boards behave as protocol/tilde.yaml's behaviour tables declare.

Every request rule in every mode it names, every id a board does not serve, and every
decoder check (alone and against the one after it) runs against the virtual boards, or
real ones given with --telehand-port / --deltahand-port (a real board's configuration is
read first and written back, and saved, at the end). The cases come from the generated
sdk/tilde_sdk/protocol/behaviour.py: a behaviour the firmware has and the schema does
not declare fails here."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from cobs import cobs

from tilde_sdk.protocol import Message, crc16, encode_payload
from tilde_sdk.protocol import behaviour as bh
from tilde_sdk.protocol import messages as m
from tilde_sdk.protocol.base import BehaviourRule, DecoderRule
from tilde_sdk.sim.deltahand_sim import VirtualDeltaHand
from tilde_sdk.sim.telehand_sim import VirtualTeleHand

from .conformance import RawBoard, build, request_seq

BOARDS = ("deltahand", "telehand")


def _virtual(kind: str, folder: Path) -> VirtualDeltaHand | VirtualTeleHand:
    if kind == "deltahand":
        return VirtualDeltaHand(mode="realtime", storage=folder / "flash.bin", seed=3)
    return VirtualTeleHand(mode="fast", eeprom=folder / "eeprom.bin")


def _port(sim: VirtualDeltaHand | VirtualTeleHand) -> str:
    return sim.host if isinstance(sim, VirtualDeltaHand) else sim.uart0


@pytest.fixture(scope="module", params=BOARDS)
def board(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Iterator[RawBoard]:
    kind: str = request.param
    real = request.config.getoption(f"--{kind}-port")
    if real:
        b = RawBoard(real, kind)
        saved = b.snapshot()
        try:
            yield b
        finally:
            b.restore(saved)
            b.close()
        return
    with _virtual(kind, tmp_path_factory.mktemp(kind)) as sim:
        b = RawBoard(_port(sim), kind)
        b.next_state(timeout=10.0)  # booted and streaming
        try:
            yield b
        finally:
            b.close()


def _rules(fresh: bool) -> list[BehaviourRule]:
    return [r for r in bh.RULES if r.fresh == fresh]


def _id(r: BehaviourRule) -> str:
    sent = "-".join(f"{k}={v}" for k, v in r.send)
    after = "".join(f"-after-{a}" for a, _ in r.after)
    return f"{r.board}-{r.mode}-{r.request}-{sent}{after}"


def _check(rule: BehaviourRule, sent: Message, seq: int, got: list[Message]) -> None:
    what = f"{rule.board} in {rule.mode}: {rule.request} {dict(rule.send)}"
    if rule.reply == "none":
        assert got == [], f"{what}: declared no reply, got {got}"
        return
    assert len(got) == 1, f"{what}: declared one {rule.reply}, got {got}"
    r = got[0]
    assert rule.reply == r.NAME, f"{what}: declared {rule.reply}, got {r}"
    assert request_seq(r) == seq, f"{what}: the reply names seq {request_seq(r)}, the request was {seq}"
    if isinstance(r, m.Nack):
        assert m.Error(r.error).name == rule.error, f"{what}: declared {rule.error}, got {m.Error(r.error).name}"
        detail = getattr(sent, rule.detail[1:]) if isinstance(rule.detail, str) else rule.detail
        assert r.detail == detail, f"{what}: declared detail {detail}, got {r.detail}"
    if isinstance(r, m.ConfigValue):
        assert isinstance(sent, (m.ConfigGet, m.ConfigSet))
        assert (r.param, r.index) == (sent.param, sent.index), f"{what}: {r}"
        if isinstance(sent, m.ConfigSet):
            assert r.value == sent.value, f"{what}: the value in force is {r.value}"
    if isinstance(r, m.Stats):
        assert isinstance(sent, m.StatsGet) and r.port == sent.port, f"{what}: {r}"
    if isinstance(r, m.Pong):
        assert isinstance(sent, m.Ping) and r.token == sent.token, f"{what}: {r}"


def _run(board: RawBoard, rule: BehaviourRule) -> None:
    board.reset()
    board.enter(rule.mode)
    for name, fields in rule.after:
        board.ok(build(name, fields))
    sent = build(rule.request, rule.send)
    seq, got = board.exchange(sent, timeout=0.3 if rule.reply == "none" else 2.0)
    _check(rule, sent, seq, got)
    after = board.mode()
    assert after == (rule.then or rule.mode), f"{_id(rule)}: mode after is {after}, declared {rule.then or rule.mode}"


@pytest.mark.parametrize("rule", _rules(False), ids=_id)
def test_request(board: RawBoard, rule: BehaviourRule) -> None:
    if rule.board != board.kind:
        pytest.skip("another board's rule")
    _run(board, rule)


@pytest.mark.parametrize("rule", _rules(True), ids=_id)
def test_request_fresh_storage(rule: BehaviourRule, request: pytest.FixtureRequest, tmp_path: Path) -> None:
    if request.config.getoption(f"--{rule.board}-port"):
        pytest.skip("needs a board with nothing stored: the virtual one")
    with _virtual(rule.board, tmp_path) as sim:
        b = RawBoard(_port(sim), rule.board)
        try:
            b.next_state(timeout=10.0)
            _run(b, rule)
        finally:
            b.close()


def _unserved() -> list[tuple[str, int, str]]:
    return [
        (kind, mid, mode)
        for kind in BOARDS
        for mid, cls in m.MESSAGES.items()
        if cls.NAME not in bh.BOARD_REQUESTS[kind]
        for mode in bh.BOARD_MODES[kind]
    ]


@pytest.mark.parametrize(("kind", "mid", "mode"), _unserved(), ids=lambda v: f"{v:02X}" if isinstance(v, int) else v)
def test_unserved_id(board: RawBoard, kind: str, mid: int, mode: str) -> None:
    """An id of this schema a board does not serve: NACK UNKNOWN_MESSAGE, detail the id."""
    if kind != board.kind:
        pytest.skip("another board's case")
    board.reset()
    board.enter(mode)
    sent = m.MESSAGES[mid]()
    seq, got = board.exchange(sent)
    assert len(got) == 1 and isinstance(got[0], m.Nack), f"{kind} {mode} {sent.NAME}: {got}"
    nack = got[0]
    assert (m.Error(nack.error), nack.detail, request_seq(nack)) == (m.Error.UNKNOWN_MESSAGE, mid, seq), nack
    assert board.mode() == mode


# ---- the decoder -------------------------------------------------------------------
def _frame(version: int, mid: int, payload: bytes, *, bad_crc: bool = False) -> bytes:
    body = bytes([version, mid, 0x34, 0x12]) + payload
    crc = crc16(body) ^ (0x00FF if bad_crc else 0)
    return bytes(cobs.encode(body + crc.to_bytes(2, "little"))) + b"\x00"


PING = m.Ping(token=7).pack()
V = m.PROTOCOL_VERSION
FRAMES: dict[str, bytes] = {
    "empty": b"\x00\x00",
    "too_long": _frame(V, m.Ping.ID, bytes(range(1, m.MAX_PAYLOAD + 2))),
    "cobs": bytes.fromhex("05010200"),
    "short": bytes.fromhex("0100"),
    "crc": _frame(V, m.Ping.ID, PING, bad_crc=True),
    "version": _frame(V + 1, m.Ping.ID, PING),
    "unknown_id": _frame(V, 0x7F, b""),
    "length": _frame(V, m.Ping.ID, PING[:-1]),
}
# A frame failing a check and the one after it: the earlier one counts.
BOTH: dict[str, bytes] = {
    "too_long": bytes(cobs.encode(bytes(range(1, m.MAX_FRAME + 5))))[:-1] + b"\x00",  # too long, COBS cut short
    "cobs": bytes.fromhex("0200"),  # a code promising one byte, none: COBS, and 0 bytes (short)
    "short": bytes(cobs.encode(b"\x01\x02\x03\x04")) + b"\x00",  # 4 bytes: short, and no valid CRC
    "crc": _frame(V + 1, m.Ping.ID, PING, bad_crc=True),  # CRC and version
    "version": _frame(V + 1, 0x7F, b""),  # version and unknown id
    "unknown_id": _frame(V, 0x7F, PING),  # unknown id and (any) length
}
ERR_FIELDS = [f.name for f in m.Stats.FIELDS if f.name.startswith("err_")]


def _counts(s: m.Stats) -> dict[str, int]:
    return {k: getattr(s, k) for k in ([*ERR_FIELDS, "rx_frames"])}


def _rejected(board: RawBoard, data: bytes) -> dict[str, int]:
    """Counter deltas a frame causes (the STATS_GET that reads them adds one rx_frame), and no reply."""
    before = _counts(board.stats())
    board.drain()
    board.send_raw(data)
    got = board.replies(0.1)
    assert got == [], f"{data.hex(' ')}: a rejected frame got {got}"
    after = _counts(board.stats())
    return {k: after[k] - before[k] for k in before if after[k] != before[k]}


@pytest.mark.parametrize("rule", bh.DECODER, ids=lambda r: r.check)
def test_decoder_check(board: RawBoard, rule: DecoderRule) -> None:
    want = {"rx_frames": 1} | ({rule.counter: 1} if rule.counter else {})
    assert _rejected(board, FRAMES[rule.check]) == want, rule.doc


@pytest.mark.parametrize("check", list(BOTH), ids=str)
def test_decoder_order(board: RawBoard, check: str) -> None:
    rule = next(r for r in bh.DECODER if r.check == check)
    assert _rejected(board, BOTH[check]) == {"rx_frames": 1, str(rule.counter): 1}, f"{check} comes first"


def test_decoder_frames_are_what_they_say() -> None:
    """The test frames themselves: each valid but for the fault it carries."""
    assert encode_payload(m.Ping.ID, 0x1234, PING) == _frame(V, m.Ping.ID, PING)
    assert len(cobs.decode(FRAMES["too_long"][:-1])) == m.MAX_FRAME + 1
    assert len(cobs.decode(BOTH["short"][:-1])) < m.HEADER_SIZE + m.CRC_SIZE


# ---- link rules --------------------------------------------------------------------
def test_seq_is_not_checked(board: RawBoard) -> None:
    """Repeats and gaps in the host's seq are processed as they come: two PINGs with one seq, two PONGs."""
    board.drain()
    ping = m.Ping(token=99)
    board.send(ping, seq=500)
    board.send(ping, seq=500)
    board.send(ping, seq=9000)
    got = [r for r in board.replies(0.5) if isinstance(r, m.Pong)]
    assert len(got) == 3, got


def test_requests_answered_in_order(board: RawBoard) -> None:
    """One reply each, in the order the requests arrived, each naming its request."""
    board.drain()
    seqs = [board.send(m.Ping(token=t)) for t in range(5)]
    seqs.append(board.send(m.StatsGet(port=int(m.Port.HOST))))
    got = board.replies(0.5)
    assert [type(r) for r in got] == [m.Pong] * 5 + [m.Stats], got
    assert [r.token for r in got[:5] if isinstance(r, m.Pong)] == list(range(5))
    assert [request_seq(r) for r in got] == seqs


def test_streams_before_hello(request: pytest.FixtureRequest, tmp_path: Path) -> None:
    """Both boards stream from boot: nothing sent, the stream arrives."""
    for kind in BOARDS:
        if request.config.getoption(f"--{kind}-port"):
            continue  # a real board may have had a HELLO already: the fixture's first read shows it
        with _virtual(kind, tmp_path / kind) as sim:
            b = RawBoard(_port(sim), kind)
            try:
                b.next_state(timeout=10.0)
                assert b.drain() == [], "a reply with no request"
            finally:
                b.close()


@pytest.mark.parametrize("action", [0, 1], ids=["hold", "stop"])
def test_watchdog(board: RawBoard, action: int) -> None:
    """POSITION with no target for WATCHDOG_MS: WATCHDOG once, latched, the mode kept; held (0) or
    motors off (1) until the next target, which moves on at once; latched until FAULT_CLEAR, raised
    again at once by a clear while still silent, not run in IDLE."""
    if board.kind != "deltahand":
        pytest.skip("the DeltaHand's watchdog")
    board.reset()
    wd = 1 << int(m.FaultCode.WATCHDOG)
    board.ok(m.ConfigSet(param=int(m.ParamId.WATCHDOG_MS), value=50))
    board.ok(m.ConfigSet(param=int(m.ParamId.WATCHDOG_ACTION), value=action))
    board.enter("POSITION")
    faults: list[m.Fault] = []
    end = time.monotonic() + 2.0
    while time.monotonic() < end and not faults:
        faults = [f for f in board.streamed(0.05) if isinstance(f, m.Fault)]
    assert [f.fault for f in faults] == [int(m.FaultCode.WATCHDOG)], faults
    s = board.next_state()
    assert isinstance(s, m.JointState) and s.mode == int(m.Mode.POSITION) and s.fault_flags & wd
    if action == 1:
        assert not any(s.effort), f"stop: the motors are off, {s.effort}"
    assert not [f for f in board.streamed(0.3) if isinstance(f, m.Fault)], "raised once"
    here = s.position_um
    board.send(m.SetTargets(target_um=tuple(min(19000, p + 2000) for p in here)))
    later = [x for x in board.streamed(0.04) if isinstance(x, m.JointState)]
    assert later and all(x.fault_flags & wd for x in later), "latched until FAULT_CLEAR"
    assert any(x.target_um != s.target_um for x in later), "the next target moves on at once"
    # Cleared while no target comes: raised (and sent) again at the next control step.
    board.ok(m.FaultClear(mask=wd))
    again = [f for f in board.streamed(0.5) if isinstance(f, m.Fault)]
    assert [f.fault for f in again][:1] == [int(m.FaultCode.WATCHDOG)], again
    # In IDLE the watchdog does not run: cleared stays cleared.
    board.ok(m.SetMode(mode=int(m.Mode.IDLE)))
    board.ok(m.FaultClear(mask=wd))
    s3 = board.next_state()
    assert isinstance(s3, m.JointState) and not s3.fault_flags & wd, s3
