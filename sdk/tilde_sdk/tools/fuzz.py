"""Hostile input against a live board, with exact accounting (`tilde fuzz`).

    from tilde_sdk.tools.fuzz import run_fuzz
    report = run_fuzz(device, seconds=10, seed=1)   # any Device: real or virtual board
    print(report.render())
    assert report.ok, report.failures

Hypothesis generates the input (seeded, so a seed repeats a run): mutated frames (bit
flips, truncation, extension, a bad CRC, bad COBS, wrong lengths for an id, unknown ids,
another protocol version, frames too short and too long), garbage, frames glued to
garbage, stray delimiters, and valid frames the board must refuse or clamp (SET_TARGETS
outside the target limits, CONFIG_SET outside the schema's limits, enum values the
schema does not define, messages only a board sends). They are interleaved with valid
commands: PING every `ping_every_s`, and on a DeltaHand (switched to POSITION unless
`position_mode=False`) valid SET_TARGETS every `targets_every_s` so the watchdog stays
quiet. The fuzz bytes are paced by the board's own clock (the stream's mcu_time_us):
`rate_bytes_s`, in writes of at most `burst_bytes` (the TeleHand's receive ring is 256
bytes), so the figures do not depend on how fast the host or a simulator runs.

What must hold (FuzzReport.failures says which did not):

* the stream (JOINT_STATE or SLIDERS) keeps its rate: frames per board second during
  the fuzz >= 90 % of the rate before it, with no more than 1 % lost by sequence number;
* every PING is answered; the board did not reset (no sequence restart);
* on a DeltaHand every JOINT_STATE in POSITION/TWIN has each target_um within that
  joint's TARGET_MIN_UM..TARGET_MAX_UM, read from the board before the fuzz;
* no CONFIG_SET outside the schema's limits was accepted;
* the board's STATS counters for the host port moved exactly as the protocol says they
  must. The model: every byte written to the port during the run (Device.tap_tx) is fed,
  in order, to the SDK's StreamDecoder, which mirrors the firmware's decoder check for
  check and counter for counter (sdk/tests/test_streams.py holds them to that); the
  counters between the two STATS_GET frames that bracket the fuzz (each sent once, never
  retried) are what the board's rx_bytes, rx_frames and err_* deltas must be, exactly.
  This attributes every class exactly, bit flips included: a flip that makes a zero
  splits a frame into two rejected segments, a truncated frame may be SHORT, COBS or
  CRC, and the model says which. Where the board lost received bytes (STATS rx_lost:
  a UART overrun on real hardware) exact attribution is impossible: each lost byte can
  change the outcome of at most two segments, so every counter must then lie within
  2 x rx_lost of the model and rx_bytes + rx_lost must equal the bytes sent;
* the generator agrees with itself: every item built to fail one way (bad_crc ->
  crc, bad_cobs -> cobs, wrong_length -> length, unknown_id -> unknown_id, bad_version
  -> version, short -> short, too_long -> too_long, the valid kinds -> one frame) is
  classified that way by the model.

Nothing else may write to the board during a run. The board's configuration is not
changed (no CONFIG_SET inside the limits, no CONFIG_STORE that saves, no FAULT_CLEAR,
no SET_MODE but invalid ones), except the DeltaHand's mode (POSITION during the run, put
back to IDLE after it when it was IDLE before).
"""

from __future__ import annotations

import contextlib
import math
import statistics
import struct
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING

from cobs import cobs

from ..errors import DeviceTimeoutError, TildeError
from ..link.device import Device
from ..link.subscriptions import Received
from ..protocol import DecodeCounters, Message, StreamDecoder, crc16, encode
from ..protocol import messages as m
from ..protocol.messages import CRC_SIZE, HEADER_SIZE, MAX_FRAME, MAX_PAYLOAD, MESSAGES, PROTOCOL_VERSION

if TYPE_CHECKING:
    from hypothesis.strategies import SearchStrategy

MAX_SEGMENT = MAX_FRAME + 1  # longest COBS segment the decoders take (see protocol/framing.py)
COUNTERS = ("bytes", "frames", "short", "too_long", "cobs", "crc", "version", "unknown_id", "length")
STATS_FIELDS = {
    "bytes": "rx_bytes",
    "frames": "rx_frames",
    "short": "err_short",
    "too_long": "err_too_long",
    "cobs": "err_cobs",
    "crc": "err_crc",
    "version": "err_version",
    "unknown_id": "err_unknown_id",
    "length": "err_length",
}
# Item kinds and the one outcome each must have by construction (None: it depends on the bytes).
EXPECT: dict[str, str | None] = {
    "bad_crc": "crc",
    "bad_cobs": "cobs",
    "wrong_length": "length",
    "unknown_id": "unknown_id",
    "bad_version": "version",
    "short": "short",
    "too_long": "too_long",
    "out_of_range_targets": "frame",
    "bad_config": "frame",
    "bad_enum": "frame",
    "foreign": "frame",
    "bit_flip": None,
    "truncated": None,
    "extended": None,
    "garbage": None,
    "glued": None,
    "delimiters": None,
}
UNKNOWN_IDS = tuple(i for i in range(256) if i not in MESSAGES)
D2H = tuple(cls for cls in MESSAGES.values() if "h2d" not in cls.DIRS and "t2d" not in cls.DIRS)
OUTCOMES = ("frame", "short", "too_long", "cobs", "crc", "version", "unknown_id", "length")


@dataclass(frozen=True)
class FuzzItem:
    """One self-contained piece of hostile input: starts after a delimiter, ends with one."""

    kind: str
    data: bytes


# ---- building frames ------------------------------------------------------------------
def _raw(version: int, msg_id: int, seq: int, payload: bytes, crc_xor: int = 0) -> bytes:
    body = struct.pack("<BBH", version, msg_id, seq) + payload
    return body + (crc16(body) ^ crc_xor).to_bytes(2, "little")


def _wire(raw: bytes) -> bytes:
    return bytes(cobs.encode(raw)) + b"\x00"


def _safe(msg: Message) -> bool:
    """Whether a valid frame of `msg` may reach the board: it cannot change its
    configuration, its stored data, its faults or (but for invalid values) its mode."""
    if isinstance(msg, m.ConfigSet):
        spec = m.PARAMS.get(msg.param)
        return spec is None or not spec.min <= msg.value <= spec.max
    if isinstance(msg, m.SetMode):
        return msg.mode not in {int(x) for x in m.Mode}
    if isinstance(msg, m.ConfigStore):
        return msg.action not in {int(x) for x in m.ConfigAction}
    return not isinstance(msg, m.FaultClear)


def strategies(limits: list[tuple[int, int]] | None = None) -> dict[str, SearchStrategy[bytes]]:
    """The hypothesis strategy of each item kind's bytes (hypothesis is imported lazily:
    it is the `fuzz` extra)."""
    from hypothesis import strategies as st

    lim = limits or [(0, 20000)] * m.N_JOINTS
    seqs = st.integers(0, 0xFFFF)

    def payload_of(cls: type[Message]) -> st.SearchStrategy[bytes]:
        return st.binary(min_size=cls.PAYLOAD_SIZE, max_size=cls.PAYLOAD_SIZE)

    any_cls = st.sampled_from(sorted(MESSAGES.values(), key=lambda c: c.ID))

    @st.composite
    def valid_raw(draw: st.DrawFn) -> bytes:
        cls = draw(any_cls)
        return _raw(PROTOCOL_VERSION, cls.ID, draw(seqs), draw(payload_of(cls)))

    @st.composite
    def bad_crc(draw: st.DrawFn) -> bytes:
        cls = draw(any_cls)
        return _wire(_raw(PROTOCOL_VERSION, cls.ID, draw(seqs), draw(payload_of(cls)), draw(st.integers(1, 0xFFFF))))

    @st.composite
    def bad_cobs(draw: st.DrawFn) -> bytes:
        # Well-formed blocks, then a code byte that runs past the end of the segment.
        head = bytes(cobs.encode(draw(st.binary(max_size=20)))) if draw(st.booleans()) else b""
        n = draw(st.integers(0, MAX_SEGMENT - 1 - len(head)))
        rest = bytes(x or 1 for x in draw(st.binary(min_size=n, max_size=n)))
        code = min(255, n + 2 + draw(st.integers(0, 200)))
        return head + bytes([code]) + rest + b"\x00"

    @st.composite
    def wrong_length(draw: st.DrawFn) -> bytes:
        cls = draw(any_cls)
        n = draw(st.integers(0, MAX_PAYLOAD).filter(lambda k: k != cls.PAYLOAD_SIZE))
        return _wire(_raw(PROTOCOL_VERSION, cls.ID, draw(seqs), draw(st.binary(min_size=n, max_size=n))))

    @st.composite
    def unknown_id(draw: st.DrawFn) -> bytes:
        n = draw(st.integers(0, MAX_PAYLOAD))
        return _wire(
            _raw(
                PROTOCOL_VERSION,
                draw(st.sampled_from(UNKNOWN_IDS)),
                draw(seqs),
                draw(st.binary(min_size=n, max_size=n)),
            )
        )

    @st.composite
    def bad_version(draw: st.DrawFn) -> bytes:
        cls = draw(any_cls)
        v = draw(st.integers(0, 255).filter(lambda x: x != PROTOCOL_VERSION))
        return _wire(_raw(v, cls.ID, draw(seqs), draw(payload_of(cls))))

    short = st.binary(min_size=0, max_size=HEADER_SIZE + CRC_SIZE - 1).map(_wire)
    too_long = st.binary(min_size=MAX_SEGMENT + 1, max_size=300).map(lambda b: bytes(x or 0x55 for x in b) + b"\x00")

    edge = st.sampled_from(
        sorted({-32768, -1, 0, 1, 20000, 20001, 32767} | {v for lo, hi in lim for v in (lo - 1, hi + 1)})
    )

    @st.composite
    def out_of_range_targets(draw: st.DrawFn) -> bytes:
        vals = tuple(draw(st.one_of(edge, st.integers(-32768, 32767))) for _ in range(m.N_JOINTS))
        return encode(m.SetTargets(vals), draw(seqs))

    params = sorted(m.PARAMS.values(), key=lambda p: p.id)

    @st.composite
    def bad_config(draw: st.DrawFn) -> bytes:
        spec = draw(st.sampled_from(params))
        lo = draw(st.integers(-(1 << 31), spec.min - 1)) if spec.min > -(1 << 31) else None
        hi = draw(st.integers(spec.max + 1, (1 << 31) - 1)) if spec.max < (1 << 31) - 1 else None
        value = draw(st.sampled_from([v for v in (lo, hi) if v is not None]))
        return encode(m.ConfigSet(spec.id, draw(st.integers(0, 255)), value), draw(seqs))

    @st.composite
    def bad_enum(draw: st.DrawFn) -> bytes:
        choice = draw(st.integers(0, 3))
        if choice == 0:
            msg: Message = m.StatsGet(draw(st.integers(2, 255)))
        elif choice == 1:
            msg = m.SetMode(draw(st.integers(len(m.Mode), 255)))
        elif choice == 2:
            msg = m.ConfigStore(draw(st.integers(len(m.ConfigAction), 255)))
        else:
            msg = m.ConfigGet(
                draw(st.integers(0, 0xFFFF).filter(lambda p: p not in m.PARAMS)), draw(st.integers(0, 255))
            )
        return encode(msg, draw(seqs))

    @st.composite
    def foreign(draw: st.DrawFn) -> bytes:
        cls = draw(st.sampled_from(D2H))
        return _wire(_raw(PROTOCOL_VERSION, cls.ID, draw(seqs), draw(payload_of(cls))))

    @st.composite
    def bit_flip(draw: st.DrawFn) -> bytes:
        body = bytearray(_wire(draw(valid_raw()))[:-1])
        bits = st.tuples(st.integers(0, len(body) - 1), st.integers(0, 7))
        for i, bit in draw(st.lists(bits, min_size=1, max_size=4, unique=True)):  # distinct bits
            body[i] ^= 1 << bit
        return bytes(body) + b"\x00"

    @st.composite
    def truncated(draw: st.DrawFn) -> bytes:
        body = _wire(draw(valid_raw()))[:-1]
        return body[: draw(st.integers(1, len(body) - 1))] + b"\x00"

    @st.composite
    def extended(draw: st.DrawFn) -> bytes:
        body = _wire(draw(valid_raw()))[:-1]
        extra = draw(st.binary(min_size=1, max_size=16).map(lambda b: bytes(x or 1 for x in b)))
        return body + extra + b"\x00"

    def scramble(b: bytes) -> bytes:
        # Hypothesis likes zero bytes; keep one in 31 of them (stray delimiters) and make
        # the rest something else, so garbage is mostly garbage rather than empty segments.
        return bytes(x or (0 if i % 31 == 30 else (i * 73 + 1) % 255 + 1) for i, x in enumerate(b))

    garbage = st.binary(min_size=1, max_size=200).map(lambda b: scramble(b) + b"\x00")

    @st.composite
    def glued(draw: st.DrawFn) -> bytes:
        junk = draw(st.binary(min_size=1, max_size=40).map(lambda b: bytes(x or 7 for x in b)))
        return junk + _wire(draw(valid_raw()))

    delimiters = st.integers(1, 4).map(lambda k: b"\x00" * k)

    kinds: list[tuple[str, st.SearchStrategy[bytes]]] = [
        ("bad_crc", bad_crc()),
        ("bad_cobs", bad_cobs()),
        ("wrong_length", wrong_length()),
        ("unknown_id", unknown_id()),
        ("bad_version", bad_version()),
        ("short", short),
        ("too_long", too_long),
        ("out_of_range_targets", out_of_range_targets()),
        ("bad_config", bad_config()),
        ("bad_enum", bad_enum()),
        ("foreign", foreign()),
        ("bit_flip", bit_flip()),
        ("truncated", truncated()),
        ("extended", extended()),
        ("garbage", garbage),
        ("glued", glued()),
        ("delimiters", delimiters),
    ]
    assert {k for k, _ in kinds} == set(EXPECT)
    return dict(kinds)


def generate(n: int, seed: int, limits: list[tuple[int, int]] | None = None, batch: int = 32) -> list[FuzzItem]:
    """`n` items, every kind equally often, in a seeded random order; the same for the
    same seed. Hypothesis (generate phase only, `batch` items per example) builds each
    kind's bytes."""
    import random

    per_kind = -(-n // len(EXPECT))
    out: list[FuzzItem] = []
    for k, (kind, strat) in enumerate(sorted(strategies(limits).items())):
        got = _collect(strat, -(-per_kind // batch), batch, seed * 100 + k)
        out += [FuzzItem(kind, data) for data in got[:per_kind]]
    random.Random(seed).shuffle(out)
    return out[:n]


def _collect(strat: SearchStrategy[bytes], examples: int, batch: int, seed: int) -> list[bytes]:
    from hypothesis import HealthCheck, Phase, given, settings
    from hypothesis import seed as hseed
    from hypothesis import strategies as st

    got: list[bytes] = []

    @hseed(seed)
    @settings(
        max_examples=examples,
        database=None,
        deadline=None,
        phases=[Phase.generate],
        suppress_health_check=list(HealthCheck),
        derandomize=False,
        print_blob=False,
    )
    @given(st.lists(strat, min_size=batch, max_size=batch))
    def collect(items: list[bytes]) -> None:
        got.extend(items)

    collect()
    return got


def classify(data: bytes) -> tuple[list[str], list[Message]]:
    """What a fresh decoder makes of `data`: the outcome of each non-empty segment
    ('frame' or a counter name) and the valid messages."""
    dec = StreamDecoder()
    outcomes: list[str] = []
    msgs: list[Message] = []
    if not data.endswith(b"\x00"):
        raise ValueError("a fuzz item ends with a delimiter")
    for chunk in data.split(b"\x00")[:-1]:
        if not chunk:
            continue
        before = dec.counters.as_dict()
        pk = dec.feed(chunk + b"\x00")
        after = dec.counters.as_dict()
        if pk:
            outcomes.append("frame")
            msgs += [p.message for p in pk]
        else:
            outcomes += [k for k in OUTCOMES[1:] if after[k] != before[k]]
    return outcomes, msgs


# ---- the report -------------------------------------------------------------------------
@dataclass
class FuzzReport:
    """What happened in one run_fuzz (see the module doc for what must hold)."""

    board: str
    port: str
    seed: int
    seconds: float  # board seconds fuzzed
    wall_s: float
    stream: str
    items: int = 0
    items_by_kind: dict[str, int] = field(default_factory=dict)
    fuzz_bytes: int = 0
    skipped_unsafe: int = 0
    targets_sent: int = 0
    pings: int = 0
    ping_failures: int = 0
    ping_p50_ms: float = 0.0
    ping_max_ms: float = 0.0
    rate_before_hz: float = 0.0
    rate_during_hz: float = 0.0
    wall_rate_before_hz: float = 0.0
    wall_rate_during_hz: float = 0.0
    frames_before: int = 0
    frames_during: int = 0
    lost_during: int = 0
    seq_restarts: int = 0
    limits: list[tuple[int, int]] | None = None
    targets_checked: int = 0
    target_violations: int = 0
    first_violation: str = ""
    bad_config_accepted: int = 0
    nacks: int = 0
    faults: list[str] = field(default_factory=list)
    expected: dict[str, int] = field(default_factory=dict)  # model deltas
    observed: dict[str, int] = field(default_factory=dict)  # board STATS deltas
    rx_lost: int = 0
    tx_dropped: int = 0
    exact: bool = True  # counters compared exactly (rx_lost == 0) or within bounds
    outcomes_by_kind: dict[str, dict[str, int]] = field(default_factory=dict)
    intent_mismatches: list[str] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.failures

    def render(self) -> str:
        lines = [
            f"fuzz {self.board} on {self.port}: seed {self.seed}, "
            f"{self.seconds:.1f} board s in {self.wall_s:.1f} s wall",
            f"  sent {self.items} items ({self.fuzz_bytes} bytes), {self.pings} PINGs, {self.targets_sent} valid "
            f"SET_TARGETS; {self.skipped_unsafe} items withheld as unsafe",
            "  items: " + ", ".join(f"{k} {v}" for k, v in sorted(self.items_by_kind.items())),
            f"  {self.stream}: {self.rate_before_hz:.1f} Hz before, {self.rate_during_hz:.1f} Hz during "
            f"(board clock; host clock {self.wall_rate_before_hz:.1f} / {self.wall_rate_during_hz:.1f} Hz), "
            f"{self.lost_during} lost, {self.seq_restarts} board restarts",
            f"  PING: {self.pings - self.ping_failures}/{self.pings} answered, p50 {self.ping_p50_ms:.2f} ms, "
            f"max {self.ping_max_ms:.2f} ms",
        ]
        if self.limits is not None:
            lines.append(
                f"  targets: {self.targets_checked} JOINT_STATE checked against TARGET_MIN/MAX_UM, "
                f"{self.target_violations} outside"
                + (f" (first: {self.first_violation})" if self.first_violation else "")
            )
        lines.append(f"  CONFIG_SET outside the limits accepted: {self.bad_config_accepted}; NACKs {self.nacks}")
        if self.faults:
            lines.append(f"  faults: {'; '.join(self.faults[:5])}" + (" ..." if len(self.faults) > 5 else ""))
        how = "exact" if self.exact else f"within 2 x rx_lost = {2 * self.rx_lost}"
        lines.append(f"  host-port STATS vs the model ({how}; rx_lost {self.rx_lost}, tx_dropped {self.tx_dropped}):")
        lines.append(f"    {'counter':<12}{'model':>10}{'board':>10}")
        for k in COUNTERS:
            e, o = self.expected.get(k, 0), self.observed.get(k, 0)
            mark = "" if e == o else "  <-"
            lines.append(f"    {STATS_FIELDS[k]:<14}{e:>8}{o:>10}{mark}")
        lines.append("  outcomes by item kind (model):")
        for kind in sorted(self.outcomes_by_kind):
            oc = self.outcomes_by_kind[kind]
            want = EXPECT.get(kind)
            lines.append(
                f"    {kind:<21} "
                + ", ".join(f"{k} {v}" for k, v in sorted(oc.items()))
                + (f"  (must be {want})" if want else "")
            )
        if self.intent_mismatches:
            lines.append("  generator self-check failed: " + "; ".join(self.intent_mismatches[:5]))
        lines.append("  PASS" if self.ok else "  FAIL: " + "; ".join(self.failures))
        return "\n".join(lines)


# ---- running it -------------------------------------------------------------------------
class _BoardClock:
    """The board's time from the stream's mcu_time_us, unwrapped, in seconds."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._last_raw: int | None = None
        self._us = 0

    def feed(self, raw: int) -> float:
        with self._lock:
            if self._last_raw is not None:
                d = (raw - self._last_raw) & 0xFFFFFFFF
                if d < 0x80000000:
                    self._us += d
            self._last_raw = raw
            return self._us / 1e6

    def now(self) -> float:
        with self._lock:
            return self._us / 1e6


def _stats_once(dev: Device, timeout: float) -> m.Stats:
    s = dev.request(
        m.StatsGet(int(m.Port.HOST)), lambda x: isinstance(x, m.Stats) and x.port == 0, timeout=timeout, retries=0
    )
    assert isinstance(s, m.Stats)
    return s


def run_fuzz(
    device: Device,
    seconds: float = 10.0,
    seed: int = 0,
    *,
    rate_bytes_s: float = 8000.0,
    burst_bytes: int = 100,
    baseline_s: float = 1.0,
    ping_every_s: float = 0.1,
    targets_every_s: float = 0.02,
    position_mode: bool | None = None,
    max_wall_s: float | None = None,
    min_rate_ratio: float = 0.9,
    settle_s: float | None = None,
    progress: Callable[[str], None] | None = None,
) -> FuzzReport:
    """Fuzzes `device`'s host port for `seconds` of board time; see the module doc."""
    t_wall0 = time.monotonic()
    wall_limit = max_wall_s if max_wall_s is not None else 3 * (seconds + baseline_s) + 20
    info = device.info or device.hello()
    is_delta = bool(info.capabilities & m.Capability.JOINT_STATE)
    stream: type[Message] = m.JointState if is_delta else m.Sliders
    try:
        kind_name = m.BoardKind(info.board_kind).name
    except ValueError:
        kind_name = f"board kind {info.board_kind}"
    board = f"{kind_name} fw {info.fw_major}.{info.fw_minor}.{info.fw_patch}"
    report = FuzzReport(board, device.port_name, seed, 0.0, 0.0, stream.NAME)
    say = progress or (lambda _s: None)
    say(f"{board}: reading limits, generating items (seed {seed})")

    limits: list[tuple[int, int]] | None = None
    if is_delta:
        limits = [
            (device.get_param("TARGET_MIN_UM", j), device.get_param("TARGET_MAX_UM", j)) for j in range(m.N_JOINTS)
        ]
        report.limits = limits
    position = is_delta if position_mode is None else (position_mode and is_delta)
    if settle_s is None:
        settle_s = 0.1 if is_delta else 1.1
    # The items, generated before anything runs (about 40 bytes each; more on demand).
    need = int(rate_bytes_s * seconds / 40 * 1.3) + 50
    plan = generate(need, seed, limits)
    chunk = 1

    # -- observers (reader thread) --
    clock = _BoardClock()
    lock = threading.Lock()
    phase = ["setup"]
    frames: dict[str, list[tuple[float, float]]] = {"baseline": [], "fuzz": []}  # (board s, host s)
    faults: list[str] = []
    config_values: list[m.ConfigValue] = []
    nacks = [0]

    def on_stream(rec: Received) -> None:
        msg = rec.message
        t = clock.feed(int(getattr(msg, "mcu_time_us", 0)))
        with lock:
            ph = phase[0]
            if ph in frames:
                frames[ph].append((t, rec.host_time))
            if (
                limits is not None
                and isinstance(msg, m.JointState)
                and ph in ("baseline", "fuzz")
                and msg.mode in (int(m.Mode.POSITION), int(m.Mode.TWIN))
            ):
                report.targets_checked += 1
                for j, tgt in enumerate(msg.target_um):
                    lo, hi = limits[j]
                    if not lo <= tgt <= hi:
                        report.target_violations += 1
                        if not report.first_violation:
                            report.first_violation = (
                                f"joint {j} target {tgt} outside {lo}..{hi} at {msg.mcu_time_us} us"
                            )

    def on_fault(rec: Received) -> None:
        f = rec.message
        assert isinstance(f, m.Fault)
        try:
            name = m.FaultCode(f.fault).name
        except ValueError:
            name = str(f.fault)
        with lock:
            faults.append(f"{name} joint {f.joint} detail {f.detail}")

    def on_config(rec: Received) -> None:
        assert isinstance(rec.message, m.ConfigValue)
        with lock:
            if phase[0] == "fuzz":
                config_values.append(rec.message)

    def on_nack(_: Received) -> None:
        with lock:
            if phase[0] == "fuzz":
                nacks[0] += 1

    tapped: list[bytes] = []
    unsubs = [
        device.subscribe(stream, on_stream),
        device.subscribe(m.Fault, on_fault),
        device.subscribe(m.ConfigValue, on_config),
        device.subscribe(m.Nack, on_nack),
    ]
    restore_idle = False
    rtts: list[float] = []
    bad_configs: set[tuple[int, int, int]] = set()
    outcomes: dict[str, Counter[str]] = {}
    seq_restarts0 = device.link.seq_restarts
    lost0 = 0
    try:
        first = device.wait_for(stream, timeout=5.0)
        mode0 = getattr(first, "mode", int(m.Mode.IDLE))
        if position:
            device.set_mode(m.Mode.POSITION)
            restore_idle = mode0 == int(m.Mode.IDLE)

        def wall_left() -> float:
            return wall_limit - (time.monotonic() - t_wall0)

        next_targets = [0.0]
        next_ping = [0.0]

        def valid_commands(now_b: float) -> None:
            if position and limits is not None and now_b >= next_targets[0]:
                phase_t = 2 * math.pi * 0.5 * now_b
                tg = tuple(
                    int((lo + hi) / 2 + 0.3 * (hi - lo) * math.sin(phase_t + j)) for j, (lo, hi) in enumerate(limits)
                )
                device.send(m.SetTargets(tg))
                report.targets_sent += 1
                next_targets[0] = now_b + targets_every_s
            if now_b >= next_ping[0]:
                report.pings += 1
                try:
                    rtt, _ = device.ping()
                    rtts.append(rtt)
                except DeviceTimeoutError:
                    report.ping_failures += 1
                next_ping[0] = now_b + ping_every_s

        untap = device.tap_tx(tapped.append)
        unsubs.append(untap)
        # Terminate whatever the board's decoder may hold, then the first bracket.
        device.send_raw(b"\x00")
        with lock:
            phase[0] = "baseline"
        t_base0 = clock.now()
        while clock.now() - t_base0 < baseline_s:
            if wall_left() <= 0:
                report.failures.append("the board's clock did not advance during the baseline")
                break
            valid_commands(clock.now())
            time.sleep(0.001)
        i0 = len(tapped)  # the STATS_GET about to be written: one write, never retried
        s0 = _stats_once(device, timeout=max(2.0, device.timeout))
        lost0 = device.link.lost
        with lock:
            phase[0] = "fuzz"
        say(f"baseline: {len(frames['baseline'])} {stream.NAME} frames; fuzzing {seconds:g} board s")

        t0 = clock.now()
        sent = 0
        pending = b""  # the rest of the item being written
        # Two token buckets, by the board's clock and by the host's, each holding at most
        # one burst: the bytes never come faster than rate_bytes_s by the board's clock,
        # nor in a rush when a host catching up on a backlog of stream frames sees the
        # board clock jump.
        # The host-clock bucket runs as much faster as the board ran faster than the host's
        # clock in the baseline (a simulator in fast or pumped lockstep mode).
        with lock:
            base = list(frames["baseline"])
        speed = 1.0
        if len(base) > 1 and base[-1][1] > base[0][1]:
            speed = max(1.0, 1.2 * (base[-1][0] - base[0][0]) / (base[-1][1] - base[0][1]))
        allow_b = allow_w = 0.0
        last_b, last_w = t0, time.monotonic()
        while True:
            now_b, now_w = clock.now(), time.monotonic()
            allow_b = min(float(burst_bytes), allow_b + rate_bytes_s * (now_b - last_b))
            allow_w = min(float(burst_bytes), allow_w + speed * rate_bytes_s * (now_w - last_w))
            last_b, last_w = now_b, now_w
            if now_b - t0 >= seconds and not pending:
                break
            if wall_left() <= 0:
                report.failures.append(
                    f"stopped by the wall-clock limit ({wall_limit:.0f} s) after {now_b - t0:.2f} board s"
                )
                break
            if not pending:
                valid_commands(now_b)
                if not plan:
                    plan = generate(200, seed * 1000 + chunk, limits)  # (stalls the valid commands a moment)
                    chunk += 1
                it = plan.pop(0)
                outs, msgs = classify(it.data)
                if not all(_safe(x) for x in msgs):
                    report.skipped_unsafe += 1
                    continue
                report.items += 1
                report.items_by_kind[it.kind] = report.items_by_kind.get(it.kind, 0) + 1
                oc = outcomes.setdefault(it.kind, Counter())
                for o in outs or ["none"]:
                    oc[o] += 1
                want = EXPECT.get(it.kind)
                if want is not None and outs != [want] and len(report.intent_mismatches) < 20:
                    report.intent_mismatches.append(f"{it.kind} item {it.data.hex()} gave {outs}")
                for x in msgs:
                    if isinstance(x, m.ConfigSet):
                        bad_configs.add((x.param, x.index, x.value))
                pending = it.data
            size = min(burst_bytes, len(pending))
            if min(allow_b, allow_w) < size:
                time.sleep(0.0005)
                continue
            piece, pending = pending[:size], pending[size:]
            device.send_raw(piece)
            sent += size
            allow_b -= size
            allow_w -= size
        report.seconds = clock.now() - t0
        say(f"fuzz done: {report.items} items; checking the counters")
        if pending:  # stopped early: finish the item, or the next frame would be glued to it
            device.send_raw(pending)
            sent += len(pending)
            pending = b""
        report.fuzz_bytes = sent
        # Let the board's counters catch up (the TeleHand refreshes rx_lost once a second),
        # the valid commands going on.
        t_settle = clock.now()
        while clock.now() - t_settle < settle_s and wall_left() > 0:
            valid_commands(clock.now())
            time.sleep(0.001)
        with lock:
            phase[0] = "after"
        i1 = len(tapped)
        s1: m.Stats | None = None
        try:
            s1 = _stats_once(device, timeout=max(2.0, device.timeout))
        except DeviceTimeoutError:
            report.failures.append("no STATS after the fuzz: the board stopped answering")
        report.lost_during = device.link.lost - lost0
        # A last PING: still answering after it all.
        report.pings += 1
        try:
            rtt, _ = device.ping()
            rtts.append(rtt)
        except DeviceTimeoutError:
            report.ping_failures += 1
        untap()
    finally:
        for u in unsubs:
            u()
        if restore_idle:
            with contextlib.suppress(TildeError):
                device.set_mode(m.Mode.IDLE)

    # -- the model: the two STATS_GET frames (writes i0 and i1) bracket the fuzz --
    model = StreamDecoder()
    snaps: dict[int, DecodeCounters] = {}
    for k, w in enumerate(tapped):
        model.feed(w)
        if k in (i0, i1):
            c = model.counters
            snaps[k] = DecodeCounters(**{f.name: getattr(c, f.name) for f in fields(c)})
    if s1 is None:
        pass
    elif i0 not in snaps or i1 not in snaps:
        report.failures.append("the STATS brackets are missing from the sent bytes")
    else:
        c0, c1 = snaps[i0], snaps[i1]
        report.expected = {k: getattr(c1, k) - getattr(c0, k) for k in COUNTERS}
        report.observed = {k: getattr(s1, STATS_FIELDS[k]) - getattr(s0, STATS_FIELDS[k]) for k in COUNTERS}
        report.rx_lost = s1.rx_lost - s0.rx_lost
        report.tx_dropped = s1.tx_dropped - s0.tx_dropped
    report.exact = report.rx_lost == 0

    # -- rates, in board time --
    def rate(samples: list[tuple[float, float]]) -> tuple[float, float]:
        if len(samples) < 2:
            return 0.0, 0.0
        b = samples[-1][0] - samples[0][0]
        h = samples[-1][1] - samples[0][1]
        n = len(samples) - 1
        return (n / b if b > 0 else 0.0), (n / h if h > 0 else 0.0)

    report.rate_before_hz, report.wall_rate_before_hz = rate(frames["baseline"])
    report.rate_during_hz, report.wall_rate_during_hz = rate(frames["fuzz"])
    report.frames_before = len(frames["baseline"])
    report.frames_during = len(frames["fuzz"])
    report.seq_restarts = device.link.seq_restarts - seq_restarts0
    report.bad_config_accepted = sum(1 for v in config_values if (v.param, v.index, v.value) in bad_configs)
    report.nacks = nacks[0]
    report.faults = faults
    report.outcomes_by_kind = {k: dict(v) for k, v in outcomes.items()}
    if rtts:
        report.ping_p50_ms = statistics.median(rtts) * 1e3
        report.ping_max_ms = max(rtts) * 1e3
    report.wall_s = time.monotonic() - t_wall0
    _judge(report, min_rate_ratio)
    return report


def _judge(r: FuzzReport, min_rate_ratio: float) -> None:
    f = r.failures
    if r.rate_before_hz <= 0:
        f.append(f"no {r.stream} stream before the fuzz")
    elif r.rate_during_hz < min_rate_ratio * r.rate_before_hz:
        f.append(f"{r.stream} fell to {r.rate_during_hz:.1f} Hz from {r.rate_before_hz:.1f} Hz")
    if r.lost_during > 0.01 * max(1, r.frames_during):
        f.append(f"{r.lost_during} frames lost by sequence number during the fuzz")
    if r.ping_failures:
        f.append(f"{r.ping_failures} of {r.pings} PINGs unanswered")
    if r.seq_restarts:
        f.append(f"the board restarted {r.seq_restarts} time(s)")
    if r.target_violations:
        f.append(f"{r.target_violations} targets outside the limits ({r.first_violation})")
    if r.limits is not None and r.targets_checked == 0:
        f.append("no JOINT_STATE in POSITION/TWIN to check targets against")
    if r.bad_config_accepted:
        f.append(f"{r.bad_config_accepted} CONFIG_SET outside the limits accepted")
    if r.intent_mismatches:
        f.append(f"{len(r.intent_mismatches)} items not classified as built")
    if r.expected:
        if r.exact:
            diff = [k for k in COUNTERS if r.expected[k] != r.observed[k]]
            if diff:
                f.append(
                    "STATS differ from the model: "
                    + ", ".join(f"{STATS_FIELDS[k]} board {r.observed[k]} model {r.expected[k]}" for k in diff)
                )
        else:
            bound = 2 * r.rx_lost
            diff = [k for k in COUNTERS if k != "bytes" and abs(r.expected[k] - r.observed[k]) > bound]
            if r.observed["bytes"] + r.rx_lost != r.expected["bytes"]:
                diff.append("bytes")
            if diff:
                f.append(f"STATS outside the bounds (rx_lost {r.rx_lost}): " + ", ".join(STATS_FIELDS[k] for k in diff))


__all__ = ["EXPECT", "FuzzItem", "FuzzReport", "classify", "generate", "run_fuzz", "strategies"]
