"""A board spoken to frame by frame, with no SDK Device in between, so every reply is seen:
the driver of the conformance tests (test_conformance.py), which run the behaviour tables
of protocol/tilde.yaml (sdk/tilde_sdk/protocol/behaviour.py) against a board."""

from __future__ import annotations

import queue
import threading
import time
from typing import Any

import serial

from tilde_sdk.protocol import SCHEMA_HASH, Message, StreamDecoder, encode
from tilde_sdk.protocol import behaviour as bh
from tilde_sdk.protocol import messages as m

STREAMS = (m.JointState, m.Sliders, m.Fault)
QUIET_S = 0.05  # after a reply: how long nothing else may come


def build(name: str, send: tuple[tuple[str, int], ...]) -> Message:
    """The message `name` with the fields of a rule (the rest 0; a number fills an array)."""
    cls = next(c for c in m.MESSAGES.values() if name == c.NAME)
    kw: dict[str, Any] = {}
    for f in cls.FIELDS:
        v = dict(send).get(f.name, 0)
        if v == bh.HASH and f.name == "host_schema_hash":
            v = SCHEMA_HASH
        kw[f.name] = (v,) * f.count if f.count > 1 else v
    return cls(**kw)


def request_seq(msg: Message) -> int | None:
    """The seq of the request a reply names (every reply names one); None for any other message."""
    v = getattr(msg, "request_seq", None)
    return v if isinstance(v, int) else None


def _collect(q: queue.Queue[Message], wait_s: float) -> list[Message]:
    """Everything `q` yields within `wait_s`."""
    end = time.monotonic() + wait_s
    out = []
    while (left := end - time.monotonic()) > 0:
        try:
            out.append(q.get(timeout=left))
        except queue.Empty:
            break
    return out


class RawBoard:
    """One board's host port: frames out with our own seq, every frame in on a queue."""

    def __init__(self, port: str, kind: str, baud: int = 1_000_000) -> None:
        self.kind = kind
        self.ser = serial.Serial(port, baud, timeout=0.01)
        self.decoder = StreamDecoder()
        self._seq = 0x4000
        self._replies: queue.Queue[Message] = queue.Queue()
        self._states: queue.Queue[Message] = queue.Queue()
        self._stop = threading.Event()
        self._reader = threading.Thread(target=self._read, name=f"conformance-{kind}", daemon=True)
        self._reader.start()

    def close(self) -> None:
        self._stop.set()
        self._reader.join(timeout=2.0)
        self.ser.close()

    def _read(self) -> None:
        while not self._stop.is_set():
            data = self.ser.read(4096)
            for pkt in self.decoder.feed(data):
                (self._states if isinstance(pkt.message, STREAMS) else self._replies).put(pkt.message)

    # ---- sending ----------------------------------------------------------------
    def next_seq(self) -> int:
        self._seq = (self._seq + 1) & 0xFFFF
        return self._seq

    def send(self, msg: Message, seq: int | None = None) -> int:
        s = self.next_seq() if seq is None else seq
        self.ser.write(encode(msg, s))
        return s

    def send_raw(self, data: bytes) -> None:
        self.ser.write(data)

    # ---- receiving --------------------------------------------------------------
    def drain(self) -> list[Message]:
        out = []
        while True:
            try:
                out.append(self._replies.get_nowait())
            except queue.Empty:
                return out

    def replies(self, wait_s: float) -> list[Message]:
        """Every reply (not a stream frame) that arrives within `wait_s`."""
        return _collect(self._replies, wait_s)

    def exchange(self, msg: Message, timeout: float = 2.0, quiet: float = QUIET_S) -> tuple[int, list[Message]]:
        """Sends `msg`; returns its seq and every reply up to `quiet` s after the first (none: [])."""
        self.drain()
        seq = self.send(msg)
        try:
            first = self._replies.get(timeout=timeout)
        except queue.Empty:
            return seq, []
        return seq, [first, *self.replies(quiet)]

    def request(self, msg: Message, timeout: float = 2.0) -> Message:
        """The one reply to `msg`; AssertionError when there is none."""
        _, got = self.exchange(msg, timeout, quiet=0.0)
        assert got, f"{msg.NAME}: no reply in {timeout} s"
        return got[0]

    def ok(self, msg: Message, busy_s: float = 2.0) -> Message:
        """A request that must succeed (BUSY retried for `busy_s`)."""
        end = time.monotonic() + busy_s
        while True:
            r = self.request(msg)
            if isinstance(r, m.Nack) and r.error == m.Error.BUSY and time.monotonic() < end:
                time.sleep(0.01)
                continue
            assert not isinstance(r, m.Nack), f"{msg.NAME} {msg}: {m.Error(r.error).name}"
            return r

    def stats(self, port: int = int(m.Port.HOST)) -> m.Stats:
        r = self.request(m.StatsGet(port=port))
        assert isinstance(r, m.Stats), r
        return r

    def streamed(self, wait_s: float) -> list[Message]:
        """Every stream frame (JOINT_STATE, SLIDERS, FAULT) that arrives within `wait_s`."""
        return _collect(self._states, wait_s)

    def next_state(self, timeout: float = 2.0) -> Message:
        """The first stream frame of the board's kind to arrive from now on."""
        want = m.JointState if self.kind == "deltahand" else m.Sliders
        while True:
            try:
                self._states.get_nowait()
            except queue.Empty:
                break
        end = time.monotonic() + timeout
        while (left := end - time.monotonic()) > 0:
            try:
                s = self._states.get(timeout=left)
            except queue.Empty:
                break
            if isinstance(s, want):
                return s
        raise AssertionError(f"no {want.NAME} in {timeout} s")

    def mode(self) -> str:
        """The mode now: the DeltaHand's JOINT_STATE.mode; the TeleHand's TWIN_ENABLED status bit."""
        if self.kind == "deltahand":
            s = self.next_state()
            assert isinstance(s, m.JointState)
            return m.Mode(s.mode).name
        info = self.request(m.Hello(host_protocol_version=m.PROTOCOL_VERSION, host_schema_hash=SCHEMA_HASH))
        assert isinstance(info, m.Info), info
        return "TWIN" if info.status & m.Status.TWIN_ENABLED else "IDLE"

    # ---- modes ------------------------------------------------------------------
    def reset(self) -> None:
        """Back to the boot state: faults cleared, IDLE, the default configuration."""
        self.ok(m.FaultClear(mask=0xFFFF))
        self.ok(m.SetMode(mode=int(m.Mode.IDLE)))
        self.ok(m.ConfigStore(action=int(m.ConfigAction.DEFAULTS)))
        self.ok(m.FaultClear(mask=0xFFFF))

    def enter(self, mode: str) -> None:
        if mode != "IDLE":
            self.ok(m.SetMode(mode=int(m.Mode[mode])))
        assert self.mode() == mode, f"could not enter {mode}"

    # ---- a real board's configuration, kept across the suite --------------------
    def snapshot(self) -> list[tuple[int, int, int]]:
        out = []
        for p in m.PARAMS.values():
            if self.kind not in p.boards:
                continue
            for i in range(m.N_JOINTS if p.per_joint else 1):
                r = self.ok(m.ConfigGet(param=p.id, index=i))
                assert isinstance(r, m.ConfigValue)
                out.append((p.id, i, r.value))
        return out

    def restore(self, values: list[tuple[int, int, int]]) -> None:
        self.reset()
        for _ in range(2):  # twice: a value limited by another may need that one first
            for pid, i, v in values:
                self.request(m.ConfigSet(param=pid, index=i, value=v))
        self.ok(m.ConfigStore(action=int(m.ConfigAction.SAVE)))
