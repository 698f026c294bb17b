"""A flood of mixed valid and invalid frames in one write to a board's host port.

What an outside client does (raw bytes with os.write on the pty, not the SDK), with
the accounting to check it: every byte reaches the firmware's decoder, every valid
frame is delivered, every invalid one lands in the counter it was built for, and the
link answers a PING at once when the flood is through.

The flood (build_flood) starts with a marker PING and ends with another; each PONG's
mcu_rx_us is the board's clock when that PING was decoded, so the bytes between the
two over the time between them is the rate the board consumed the flood at, on the
board's own clock (a simulator that falls behind the wall clock does not change it).
Between them, items of these kinds, in a seeded random order:

    ping, config_get, set_targets     valid: one frame each (PONG / CONFIG_VALUE replies)
    crc       a valid frame with its CRC flipped                       -> err_crc
    version   another protocol version, CRC right                      -> err_version
    unknown   an id the schema does not define                         -> err_unknown_id
    length    a PING with 11 payload bytes                             -> err_length
    short     fewer bytes than header + CRC                            -> err_short
    truncated a wire frame cut inside its COBS block, then 0x00        -> err_cobs
    oversize  127..400 decoded bytes (also past a 254-byte COBS block) -> err_too_long
    garbage   1..200 random non-zero bytes, then 0x00        -> whatever the model says
    zeros     stray delimiters                                         -> nothing

Each built-to-fail item is checked against the SDK's StreamDecoder (which mirrors the
firmware's decoder check for check), and garbage is classified by it.
"""

from __future__ import annotations

import contextlib
import os
import random
import select
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

from cobs import cobs

from tilde_sdk.protocol import Message, StreamDecoder, crc16, encode
from tilde_sdk.protocol import messages as m

Board = Literal["deltahand", "telehand"]

FLOOD_BYTES = 1 << 20
FIRST_TOKEN = 0xF100D000
LAST_TOKEN = 0xF100D001
AFTER_TOKEN = 0xF100D002
# Counter names as the SDK's DecodeCounters has them; STATS has them as err_<name>.
ERRORS = ("short", "too_long", "cobs", "crc", "version", "unknown_id", "length")
# Items per 100 (by count). Valid frames keep the replies (PONG, CONFIG_VALUE) well
# below what a 1 Mbaud TeleHand can send back.
WEIGHTS = {
    "ping": 6, "config_get": 6, "set_targets": 18, "crc": 10, "version": 5, "unknown": 5, "length": 5,
    "short": 8, "truncated": 10, "oversize": 6, "garbage": 16, "zeros": 5,
}
TARGET_UM = 10_000  # where the virtual DeltaHand's actuators start: holding still


def _frame(body: bytes, crc_xor: int = 0) -> bytes:
    crc = crc16(body) ^ crc_xor
    return bytes(cobs.encode(body + crc.to_bytes(2, "little"))) + b"\x00"


def _body(msg_id: int, seq: int, payload: bytes, version: int = m.PROTOCOL_VERSION) -> bytes:
    return bytes([version, msg_id, seq & 0xFF, seq >> 8]) + payload


def _classify(data: bytes) -> str:
    """The decoder model's verdict on one delimited segment: 'frame' or an error name."""
    d = StreamDecoder()
    got = d.feed(data)
    c = d.counters.as_dict()
    kinds = [k for k in ERRORS if c[k]]
    if got:
        kinds.append("frame")
    assert len(kinds) == 1 and len(got) + sum(c[k] for k in ERRORS) == 1, (data.hex(), kinds)
    return kinds[0]


@dataclass
class Flood:
    data: bytes
    expected: dict[str, int]  # "frames" and the ERRORS names
    items: Counter[str]
    span_bytes: int  # from the end of the first marker PING to the end of the last
    last_at: int  # where the last marker PING starts

    def describe(self) -> str:
        kinds = ", ".join(f"{k} {n}" for k, n in sorted(self.items.items()))
        return f"{len(self.data)} bytes: {kinds}"


def build_flood(board: Board, size: int = FLOOD_BYTES, seed: int = 21) -> Flood:
    rng = random.Random(seed)
    param = m.ParamId.KP if board == "deltahand" else m.ParamId.HOST_BAUD
    unknown_id = next(i for i in range(0xFF, 0, -1) if i not in m.MESSAGES)
    kinds = list(WEIGHTS)
    weights = [WEIGHTS[k] for k in kinds]
    seq = 0
    items: Counter[str] = Counter()
    expected = Counter({"frames": 0, **{k: 0 for k in ERRORS}})

    def valid(kind: str, token: int = 0) -> bytes:
        nonlocal seq
        seq = (seq + 1) & 0xFFFF
        msg: Message
        if kind == "ping":
            msg = m.Ping(token=token, host_time_us=0)
        elif kind == "config_get":
            msg = m.ConfigGet(param=int(param), index=rng.randrange(12) if board == "deltahand" else 0)
        else:
            msg = m.SetTargets(target_um=(TARGET_UM,) * 12)
        return encode(msg, seq)

    def item(kind: str) -> tuple[bytes, str]:
        nonlocal seq
        if kind in ("ping", "config_get", "set_targets"):
            return valid(kind, token=items[kind]), "frame"
        seq = (seq + 1) & 0xFFFF
        if kind == "crc":
            return _frame(_body(m.Ping.ID, seq, rng.randbytes(12)), crc_xor=1 << rng.randrange(16)), "crc"
        if kind == "version":
            return _frame(_body(m.Ping.ID, seq, rng.randbytes(12), version=m.PROTOCOL_VERSION ^ 0x80)), "version"
        if kind == "unknown":
            return _frame(_body(unknown_id, seq, rng.randbytes(rng.randrange(0, 20)))), "unknown_id"
        if kind == "length":
            return _frame(_body(m.Ping.ID, seq, rng.randbytes(11))), "length"
        if kind == "short":
            return bytes(cobs.encode(rng.randbytes(rng.randrange(0, 6)))) + b"\x00", "short"
        if kind == "truncated":
            wire = valid(rng.choice(("ping", "set_targets")))[:-1]
            for cut in range(len(wire) - 1, 0, -1):  # the longest cut the model calls COBS
                seg = wire[:cut] + b"\x00"
                if _classify(seg) == "cobs":
                    return seg, "cobs"
            raise AssertionError("no COBS cut in " + wire.hex())
        if kind == "oversize":
            return bytes(cobs.encode(rng.randbytes(rng.randrange(127, 401)))) + b"\x00", "too_long"
        if kind == "garbage":
            g = bytes(b or 1 for b in rng.randbytes(rng.randrange(1, 201))) + b"\x00"
            verdict = _classify(g)
            assert verdict != "frame", "garbage that decodes: pick another seed"
            return g, verdict
        return b"\x00" * rng.randrange(1, 4), ""

    out = bytearray(b"\x00")  # whatever came before ends here
    out += valid("ping", FIRST_TOKEN)
    expected["frames"] += 1
    start = len(out)
    last = valid("ping", LAST_TOKEN)
    while len(out) + len(last) < size:
        kind = rng.choices(kinds, weights)[0]
        data, verdict = item(kind)
        if len(out) + len(data) + len(last) > size:
            break
        if verdict and verdict != "frame" and kind != "garbage":
            assert _classify(data) == verdict, (kind, data.hex())
        out += data
        items[kind] += 1
        if verdict:
            expected["frames" if verdict == "frame" else verdict] += 1
    last_at = len(out)
    out += last
    span = len(out) - start
    out += b"\x00" * (size - len(out))  # exactly `size` bytes: pad with delimiters
    expected["frames"] += 1
    items["ping"] += 2
    # The whole stream, once more through the model: the items do not interfere.
    d = StreamDecoder()
    d.feed(bytes(out))
    model = d.counters.as_dict()
    assert {k: model[k] for k in expected} == dict(expected), (model, expected)
    return Flood(bytes(out), dict(expected), items, span, last_at)


@dataclass
class Pong:
    wall: float
    mcu_rx_us: int


class HostClient:
    """The board's host pty opened raw: a reader thread decodes what comes back."""

    def __init__(self, path: str) -> None:
        self.fd = os.open(path, os.O_RDWR | os.O_NOCTTY)
        self.pongs: dict[int, Pong] = {}
        self.stats: list[m.Stats] = []
        self.acks: list[m.Ack | m.Nack] = []
        self.config_values: list[m.ConfigValue] = []
        self.received: Counter[str] = Counter()
        self.seq = 0x8000
        self._stop = False
        self._cv = threading.Condition()
        self._decoder = StreamDecoder()
        self._thread = threading.Thread(target=self._read, name="flood-reader", daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while not self._stop:
            r, _, _ = select.select([self.fd], [], [], 0.05)
            if not r:
                continue
            try:
                data = os.read(self.fd, 1 << 16)
            except OSError:
                return
            now = time.monotonic()
            with self._cv:
                for p in self._decoder.feed(data):
                    msg = p.message
                    self.received[type(msg).__name__] += 1
                    if isinstance(msg, m.Pong):
                        self.pongs[msg.token] = Pong(now, msg.mcu_rx_us)
                    elif isinstance(msg, m.Stats):
                        self.stats.append(msg)
                    elif isinstance(msg, (m.Ack, m.Nack)):
                        self.acks.append(msg)
                    elif isinstance(msg, m.ConfigValue):
                        self.config_values.append(msg)
                self._cv.notify_all()

    def send(self, msg: Message) -> bytes:
        self.seq = (self.seq + 1) & 0xFFFF
        data = encode(msg, self.seq)
        os.write(self.fd, data)
        return data

    def wait(self, what: str, ok: Callable[[], bool], timeout_s: float) -> None:
        """Waits until ok() holds; AssertionError naming `what` after timeout_s."""
        with self._cv:
            if not self._cv.wait_for(ok, timeout_s):
                raise AssertionError(f"{what}: not within {timeout_s} s")

    def pong(self, token: int, timeout_s: float) -> Pong:
        self.wait(f"PONG {token:#x}", lambda: token in self.pongs, timeout_s)
        return self.pongs[token]

    def host_stats(self, timeout_s: float = 5.0) -> tuple[m.Stats, bytes]:
        """The board's STATS for its host port (the one naming the STATS_GET), and that frame."""
        sent = self.send(m.StatsGet(port=int(m.Port.HOST)))
        seq = self.seq
        self.wait("STATS", lambda: any(s.request_seq == seq for s in self.stats), timeout_s)
        return next(s for s in self.stats if s.request_seq == seq), sent

    def close(self) -> None:
        self._stop = True
        self._thread.join(2.0)
        os.close(self.fd)


def enter_position(client: HostClient, advance: Callable[[], None], timeout_s: float = 10.0) -> None:
    """DeltaHand: FAULT_CLEAR, then SET_MODE POSITION until ACKed (a board answers BUSY
    until its first control cycle has read the joints). advance() lets time pass."""
    deadline = time.monotonic() + timeout_s
    client.send(m.FaultClear(mask=0xFFFF))
    while True:
        client.send(m.SetMode(mode=int(m.Mode.POSITION)))
        seq = client.seq
        while not (got := [a for a in client.acks if (a.request_id, a.request_seq) == (m.SetMode.ID, seq)]):
            assert time.monotonic() < deadline, "no reply to SET_MODE"
            advance()
        if isinstance(got[0], m.Ack):
            return
        assert got[0].error == int(m.Error.BUSY), f"SET_MODE refused: {got[0]}"
        assert time.monotonic() < deadline, "SET_MODE still BUSY"


def lockstep_advance(sim: Any, us: int = 1000) -> Callable[[], None]:
    """For enter_position on a lockstep simulator: run `us`, give the pty a moment."""

    def advance() -> None:
        sim.run_us(us)
        time.sleep(0.001)

    return advance


def stats_delta(before: m.Stats, after: m.Stats) -> dict[str, int]:
    names = ["rx_bytes", "rx_frames", "rx_lost", "tx_dropped"] + [f"err_{k}" for k in ERRORS]
    return {k: getattr(after, k) - getattr(before, k) for k in names}


def expected_delta(flood: Flood, extra_frames: list[bytes]) -> dict[str, int]:
    """STATS deltas between two STATS_GET: the flood and the frames sent after it (the
    closing STATS_GET among them: the board counts a frame before it answers)."""
    want = {"rx_bytes": len(flood.data) + sum(len(f) for f in extra_frames),
            "rx_frames": flood.expected["frames"] + len(extra_frames), "rx_lost": 0, "tx_dropped": 0}
    want.update({f"err_{k}": flood.expected[k] for k in ERRORS})
    return want


@dataclass
class FloodResult:
    rate_bytes_s: float  # flood bytes per second of the board's clock, marker to marker
    board_s: float  # the board's time from the first marker to the last
    write_wall_s: float  # how long the one os.write took to return
    consumed_wall_s: float  # from the write to the last marker's PONG
    ping_latency_s: float  # a PING sent once the flood was through, to its PONG (wall)
    delta: dict[str, int]
    want: dict[str, int]
    pongs: int
    replies: Counter[str]


def run_flood(client: HostClient, flood: Flood, timeout_s: float, after_ping_s: float = 2.0,
              progress: Callable[[], str] | None = None) -> FloodResult:
    """One os.write of the whole flood; waits for the last marker's PONG, then PINGs.
    progress() says how far the board got, for the message when it did not finish."""
    before, _ = client.host_stats()
    result: dict[str, float | int] = {}

    def write() -> None:
        t = time.monotonic()
        with contextlib.suppress(OSError):  # EIO: the board went away mid-write
            result["n"] = os.write(client.fd, flood.data)  # one write(2): a tty takes it all
        result["wall"] = time.monotonic() - t

    t0 = time.monotonic()
    writer = threading.Thread(target=write, name="flood-writer", daemon=True)
    writer.start()
    try:
        last = client.pong(LAST_TOKEN, timeout_s)
    except AssertionError as exc:  # the writer may still be blocked: it ends with the board
        raise AssertionError(f"{exc}; {progress() if progress else ''}") from None
    writer.join(timeout_s)
    assert result.get("n") == len(flood.data), f"os.write returned {result.get('n')} of {len(flood.data)}"
    first = client.pongs[FIRST_TOKEN]
    board_s = ((last.mcu_rx_us - first.mcu_rx_us) & 0xFFFFFFFF) / 1e6
    t1 = time.monotonic()
    ping = client.send(m.Ping(token=AFTER_TOKEN, host_time_us=0))
    after = client.pong(AFTER_TOKEN, after_ping_s)
    stats, closing = client.host_stats()
    return FloodResult(
        rate_bytes_s=flood.span_bytes / board_s if board_s > 0 else float("inf"),
        board_s=board_s,
        write_wall_s=float(result["wall"]),
        consumed_wall_s=last.wall - t0,
        ping_latency_s=after.wall - t1,
        delta=stats_delta(before, stats),
        want=expected_delta(flood, [ping, closing]),
        pongs=sum(1 for t in client.pongs if t != AFTER_TOKEN),
        replies=Counter(client.received),
    )


def chunks(data: bytes, frames: int) -> list[bytes]:
    """`data` cut after every `frames`-th delimiter: the writes of a polite client."""
    out = []
    start = 0
    count = 0
    for i, b in enumerate(data):
        if b == 0:
            count += 1
            if count == frames:
                out.append(data[start : i + 1])
                start, count = i + 1, 0
    if start < len(data):
        out.append(data[start:])
    return out


@dataclass
class ReferenceResult:
    rate_bytes_s: float  # the board's read rate with input always waiting (its clock)
    board_s: float
    writes: int
    min_queued: int  # fewest host bytes waiting at any run boundary before the last marker


def run_reference(sim: Any, client: HostClient, flood: Flood, frames_per_write: int = 100,
                  step_us: int = 2000, timeout_s: float = 120.0) -> ReferenceResult:
    """The same bytes in small writes to a lockstep simulator, kept ahead of the board
    (a writer thread; the kernel blocks it while the harness is full), `run` in steps
    of step_us. With bytes always waiting (min_queued > 0 says they were), what the
    board consumed per second of its clock is its read rate: the link rate."""
    parts = chunks(flood.data, frames_per_write)

    def write() -> None:
        with contextlib.suppress(OSError):  # EIO: the board went away mid-write
            for p in parts:
                os.write(client.fd, p)

    writer = threading.Thread(target=write, name="reference-writer", daemon=True)
    writer.start()
    deadline = time.monotonic() + timeout_s
    rx0 = int(sim.stats().raw["host_rx"])
    want = min(len(flood.data), 32 << 10)
    while int(sim.stats().raw["host_rx_queued"]) < want:  # a head start before the clock moves
        assert time.monotonic() < deadline, "the harness did not take the first writes"
        time.sleep(0.01)
    min_queued = len(flood.data)
    while LAST_TOKEN not in client.pongs:
        assert time.monotonic() < deadline, f"reference: the last marker not read within {timeout_s} s"
        sim.run_us(step_us)
        raw = sim.stats().raw
        if int(raw["host_rx"]) - rx0 < flood.last_at:  # the last marker not read yet
            min_queued = min(min_queued, int(raw["host_rx_queued"]))
        time.sleep(0.0005)  # the pty hands the PONG over asynchronously
    writer.join(timeout_s)
    first, last = client.pongs[FIRST_TOKEN], client.pongs[LAST_TOKEN]
    board_s = ((last.mcu_rx_us - first.mcu_rx_us) & 0xFFFFFFFF) / 1e6
    return ReferenceResult(flood.span_bytes / board_s, board_s, len(parts), min_queued)
