"""Replies name their request (request_seq): the SDK takes the reply that names a request,
never one by type or content, so two requests of one kind in flight at once each get their
own answer and a late answer to a timed-out request is not taken for a later one. Against the
real firmware of both boards (the virtual DeltaHand, the TeleHand image in simavr) in
lockstep: the board's time stands still until the test runs it, so every request is on the
wire before the board answers any."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from tilde_sdk.errors import DeviceTimeoutError, NackError
from tilde_sdk.link.device import Device
from tilde_sdk.protocol import Message, StreamDecoder
from tilde_sdk.protocol import messages as m
from tilde_sdk.sim import VirtualDeltaHand, VirtualTeleHand

P = m.ParamId


@dataclass(frozen=True)
class Board:
    sim: VirtualDeltaHand | VirtualTeleHand
    port: str
    gets: tuple[tuple[int, int], ...]  # three (param, index) whose defaults all differ
    written: tuple[int, int]  # a (param, index) free to write


@pytest.fixture(params=["deltahand", "telehand"])
def board(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Board]:
    if request.param == "deltahand":
        with VirtualDeltaHand(mode="lockstep", storage=tmp_path / "config.bin", seed=3) as dh:
            dh.run_us(20_000)  # booted: the first control cycles
            yield Board(dh, dh.host, ((P.KP, 0), (P.KI, 0), (P.KD, 0)), (P.DEADBAND_UM, 0))
        assert dh.returncode == 0
    else:
        with VirtualTeleHand(mode="lockstep", eeprom=tmp_path / "eeprom.bin") as th:
            th.run_us(20_000)
            gets = ((P.CAL_RAW_MAX, 0), (P.FILTER_CUTOFF_HZ, 0), (P.DEADBAND_COUNTS, 0))
            yield Board(th, th.uart0, gets, (P.CAL_RAW_MIN, 0))
        assert th.returncode == 0


def default(param: tuple[int, int]) -> int:
    return m.PARAMS[param[0]].default_for(param[1])


class Wire:
    """What the host wrote to the board, frame by frame (the device's transmit tap)."""

    def __init__(self, dev: Device) -> None:
        self._data: list[bytes] = []
        self._lock = threading.Lock()
        dev.tap_tx(self._tap)

    def _tap(self, data: bytes) -> None:
        with self._lock:
            self._data.append(data)

    def wait(self, frames: int, timeout_s: float = 5.0) -> None:
        """Until `frames` frames are written: the board has them all, its time standing still."""
        deadline = time.monotonic() + timeout_s
        while len(self._data) < frames:
            assert time.monotonic() < deadline, f"only {len(self._data)} of {frames} frames written"
            time.sleep(0.001)

    def requests(self) -> dict[int, Message]:
        """seq -> request, of every frame written."""
        with self._lock:
            data = b"".join(self._data)
        return {p.seq: p.message for p in StreamDecoder().feed(data)}


def run_until(b: Board, done: Callable[[], bool], budget_us: int = 500_000) -> None:
    spent = 0
    while not done():
        assert spent < budget_us, f"not done within {budget_us} us of board time"
        b.sim.run_us(1000)
        spent += 1000
        time.sleep(0.001)  # the pty hands bytes over asynchronously


def test_two_config_gets_in_flight_each_take_their_own_reply(board: Board) -> None:
    first, a, b = board.gets
    replies: list[m.ConfigValue] = []
    with (
        Device(board.port, handshake=False, reconnect=False, timeout=10.0, retries=0) as dev,
        ThreadPoolExecutor(2) as pool,
    ):
        dev.subscribe(m.ConfigValue, lambda rec: replies.append(rec.message))  # type: ignore[arg-type]
        wire = Wire(dev)
        # A CONFIG_GET no request waits for goes first, so its reply comes first: taking the
        # first CONFIG_VALUE (by type) would answer the wrong request.
        dev.send(m.ConfigGet(*first))
        wire.wait(1)
        got_a: Future[int] = pool.submit(dev.get_param, *a)
        wire.wait(2)
        got_b: Future[int] = pool.submit(dev.get_param, *b)
        wire.wait(3)  # three CONFIG_GETs in flight, none answered
        assert not replies
        run_until(board, lambda: got_a.done() and got_b.done())
        assert (got_a.result(), got_b.result()) == (default(a), default(b))
        sent = wire.requests()
    # Each reply names its own request, the one of its parameter.
    assert len(replies) == 3
    for r in replies:
        req = sent[r.request_seq]
        assert isinstance(req, m.ConfigGet) and (req.param, req.index) == (r.param, r.index), (r, req)
        assert r.value == default((r.param, r.index))
    assert sorted(r.request_seq for r in replies) == sorted(sent)


def test_a_late_reply_to_a_timed_out_request_is_not_taken_for_a_later_one(board: Board) -> None:
    param, index = board.written
    late, now = 11, 22  # both inside every board's limits for the parameter
    with (
        Device(board.port, handshake=False, reconnect=False, timeout=0.2, retries=0) as dev,
        ThreadPoolExecutor(1) as pool,
    ):
        wire = Wire(dev)
        with pytest.raises(DeviceTimeoutError):
            dev.set_param(param, late, index)  # the board's time stands still: no answer
        # Same parameter, same index, same reply type: only request_seq tells the two apart.
        got: Future[Any] = pool.submit(dev.request, m.ConfigSet(param, index, now), m.ConfigValue, timeout=10.0)
        wire.wait(2)
        run_until(board, got.done)
        v = got.result()
        sent = wire.requests()
    assert isinstance(v, m.ConfigValue) and v.value == now
    assert sent[v.request_seq] == m.ConfigSet(param, index, now)


def test_every_reply_kind_names_its_request(board: Board) -> None:
    stop = threading.Event()

    def clock() -> None:  # time runs on, as for a board in real time
        while not stop.is_set():
            board.sim.run_us(1000)
            time.sleep(0.0005)

    ticking = threading.Thread(target=clock, daemon=True)
    ticking.start()
    seen: list[Message] = []
    try:
        with Device(board.port, reconnect=False, timeout=2.0) as dev:  # HELLO -> INFO
            wire = Wire(dev)
            for kind in (m.Info, m.Pong, m.Stats, m.Ack, m.Nack):
                dev.subscribe(kind, lambda rec: seen.append(rec.message))
            dev.hello()
            dev.ping()
            dev.stats()
            dev.set_mode(m.Mode.IDLE)
            with pytest.raises(NackError, match="UNKNOWN_PARAM"):
                dev.request(m.ConfigGet(999, 0), m.ConfigValue)
            sent = wire.requests()
    finally:
        stop.set()
        ticking.join()
    asked = {m.Info: m.Hello, m.Pong: m.Ping, m.Stats: m.StatsGet, m.Ack: m.SetMode, m.Nack: m.ConfigGet}
    assert sorted(type(x).__name__ for x in seen) == ["Ack", "Info", "Nack", "Pong", "Stats"]
    for x in seen:
        req = sent[x.request_seq]  # type: ignore[attr-defined]
        assert isinstance(req, asked[type(x)]), (x, req)
        if isinstance(x, m.Ack | m.Nack):
            assert x.request_id == req.ID
