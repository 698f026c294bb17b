"""The frame generators: a hypothesis strategy for the bytes of each item kind.

Hypothesis is imported inside each function, not at the top: it is the `fuzz` extra, and
importing the suite must not need it."""

from __future__ import annotations

import struct
from typing import TYPE_CHECKING

from cobs import cobs

from ...protocol import Message, crc16, encode
from ...protocol import messages as m
from ...protocol.messages import CRC_SIZE, HEADER_SIZE, MAX_FRAME, MAX_PAYLOAD, MESSAGES, PROTOCOL_VERSION
from .kinds import EXPECT

if TYPE_CHECKING:
    from hypothesis.strategies import SearchStrategy

MAX_SEGMENT = MAX_FRAME + 1  # longest COBS segment the decoders take (see protocol/framing.py)
UNKNOWN_IDS = tuple(i for i in range(256) if i not in MESSAGES)
D2H = tuple(cls for cls in MESSAGES.values() if "h2d" not in cls.DIRS and "t2d" not in cls.DIRS)


def strategies(limits: list[tuple[int, int]] | None = None) -> dict[str, SearchStrategy[bytes]]:
    """The hypothesis strategy of each item kind's bytes (`limits`: the joints' target limits,
    whose edges the out-of-range SET_TARGETS aim at)."""
    kinds = {**_broken_frames(), **_frames_to_refuse(limits), **_mangled()}
    assert set(kinds) == set(EXPECT)
    return kinds


# ---- building frames ------------------------------------------------------------------
def _raw(version: int, msg_id: int, seq: int, payload: bytes, crc_xor: int = 0) -> bytes:
    body = struct.pack("<BBH", version, msg_id, seq) + payload
    return body + (crc16(body) ^ crc_xor).to_bytes(2, "little")


def _wire(raw: bytes) -> bytes:
    return bytes(cobs.encode(raw)) + b"\x00"


def _seqs() -> SearchStrategy[int]:
    from hypothesis import strategies as st

    return st.integers(0, 0xFFFF)


def _payload(cls: type[Message]) -> SearchStrategy[bytes]:
    from hypothesis import strategies as st

    return st.binary(min_size=cls.PAYLOAD_SIZE, max_size=cls.PAYLOAD_SIZE)


def _any_message() -> SearchStrategy[type[Message]]:
    from hypothesis import strategies as st

    return st.sampled_from(sorted(MESSAGES.values(), key=lambda c: c.ID))


def _valid_raw() -> SearchStrategy[bytes]:
    """A valid frame of any message, before COBS: what the mutations start from."""
    from hypothesis import strategies as st

    @st.composite
    def valid_raw(draw: st.DrawFn) -> bytes:
        cls = draw(_any_message())
        return _raw(PROTOCOL_VERSION, cls.ID, draw(_seqs()), draw(_payload(cls)))

    return valid_raw()


# ---- the kinds --------------------------------------------------------------------------
def _broken_frames() -> dict[str, SearchStrategy[bytes]]:
    """Frames each built to fail exactly one of the decoder's checks."""
    from hypothesis import strategies as st

    @st.composite
    def bad_crc(draw: st.DrawFn) -> bytes:
        cls = draw(_any_message())
        return _wire(_raw(PROTOCOL_VERSION, cls.ID, draw(_seqs()), draw(_payload(cls)), draw(st.integers(1, 0xFFFF))))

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
        cls = draw(_any_message())
        n = draw(st.integers(0, MAX_PAYLOAD).filter(lambda k: k != cls.PAYLOAD_SIZE))
        return _wire(_raw(PROTOCOL_VERSION, cls.ID, draw(_seqs()), draw(st.binary(min_size=n, max_size=n))))

    @st.composite
    def unknown_id(draw: st.DrawFn) -> bytes:
        n = draw(st.integers(0, MAX_PAYLOAD))
        msg_id = draw(st.sampled_from(UNKNOWN_IDS))
        return _wire(_raw(PROTOCOL_VERSION, msg_id, draw(_seqs()), draw(st.binary(min_size=n, max_size=n))))

    @st.composite
    def bad_version(draw: st.DrawFn) -> bytes:
        cls = draw(_any_message())
        v = draw(st.integers(0, 255).filter(lambda x: x != PROTOCOL_VERSION))
        return _wire(_raw(v, cls.ID, draw(_seqs()), draw(_payload(cls))))

    # Too long for the decoder's buffer, and no zero in it to end the segment early.
    too_long = st.binary(min_size=MAX_SEGMENT + 1, max_size=300).map(lambda b: bytes(x or 0x55 for x in b) + b"\x00")
    return {
        "bad_crc": bad_crc(),
        "bad_cobs": bad_cobs(),
        "wrong_length": wrong_length(),
        "unknown_id": unknown_id(),
        "bad_version": bad_version(),
        "short": st.binary(min_size=0, max_size=HEADER_SIZE + CRC_SIZE - 1).map(_wire),
        "too_long": too_long,
    }


def _frames_to_refuse(limits: list[tuple[int, int]] | None) -> dict[str, SearchStrategy[bytes]]:
    """Valid frames the board must refuse or clamp: targets outside the limits, CONFIG_SET
    outside the schema's limits, enum values the schema does not define, messages only a
    board sends."""
    from hypothesis import strategies as st

    lim = limits or [(0, 20000)] * m.N_JOINTS
    edge = st.sampled_from(
        sorted({-32768, -1, 0, 1, 20000, 20001, 32767} | {v for lo, hi in lim for v in (lo - 1, hi + 1)})
    )

    @st.composite
    def out_of_range_targets(draw: st.DrawFn) -> bytes:
        vals = tuple(draw(st.one_of(edge, st.integers(-32768, 32767))) for _ in range(m.N_JOINTS))
        return encode(m.SetTargets(vals), draw(_seqs()))

    params = sorted(m.PARAMS.values(), key=lambda p: p.id)

    @st.composite
    def bad_config(draw: st.DrawFn) -> bytes:
        spec = draw(st.sampled_from(params))
        lo = draw(st.integers(-(1 << 31), spec.min - 1)) if spec.min > -(1 << 31) else None
        hi = draw(st.integers(spec.max + 1, (1 << 31) - 1)) if spec.max < (1 << 31) - 1 else None
        value = draw(st.sampled_from([v for v in (lo, hi) if v is not None]))
        return encode(m.ConfigSet(spec.id, draw(st.integers(0, 255)), value), draw(_seqs()))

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
            unknown_param = draw(st.integers(0, 0xFFFF).filter(lambda p: p not in m.PARAMS))
            msg = m.ConfigGet(unknown_param, draw(st.integers(0, 255)))
        return encode(msg, draw(_seqs()))

    @st.composite
    def foreign(draw: st.DrawFn) -> bytes:
        cls = draw(st.sampled_from(D2H))
        return _wire(_raw(PROTOCOL_VERSION, cls.ID, draw(_seqs()), draw(_payload(cls))))

    return {
        "out_of_range_targets": out_of_range_targets(),
        "bad_config": bad_config(),
        "bad_enum": bad_enum(),
        "foreign": foreign(),
    }


def _mangled() -> dict[str, SearchStrategy[bytes]]:
    """Valid frames mutated (bit flips, truncation, extension, glued to junk), garbage and
    stray delimiters: kinds whose outcome depends on the bytes."""
    from hypothesis import strategies as st

    @st.composite
    def bit_flip(draw: st.DrawFn) -> bytes:
        body = bytearray(_wire(draw(_valid_raw()))[:-1])
        bits = st.tuples(st.integers(0, len(body) - 1), st.integers(0, 7))
        for i, bit in draw(st.lists(bits, min_size=1, max_size=4, unique=True)):  # distinct bits
            body[i] ^= 1 << bit
        return bytes(body) + b"\x00"

    @st.composite
    def truncated(draw: st.DrawFn) -> bytes:
        body = _wire(draw(_valid_raw()))[:-1]
        return body[: draw(st.integers(1, len(body) - 1))] + b"\x00"

    @st.composite
    def extended(draw: st.DrawFn) -> bytes:
        body = _wire(draw(_valid_raw()))[:-1]
        extra = draw(st.binary(min_size=1, max_size=16).map(lambda b: bytes(x or 1 for x in b)))
        return body + extra + b"\x00"

    def scramble(b: bytes) -> bytes:
        # Hypothesis likes zero bytes; keep one in 31 of them (stray delimiters) and make
        # the rest something else, so garbage is mostly garbage rather than empty segments.
        return bytes(x or (0 if i % 31 == 30 else (i * 73 + 1) % 255 + 1) for i, x in enumerate(b))

    @st.composite
    def glued(draw: st.DrawFn) -> bytes:
        junk = draw(st.binary(min_size=1, max_size=40).map(lambda b: bytes(x or 7 for x in b)))
        return junk + _wire(draw(_valid_raw()))

    return {
        "bit_flip": bit_flip(),
        "truncated": truncated(),
        "extended": extended(),
        "garbage": st.binary(min_size=1, max_size=200).map(lambda b: scramble(b) + b"\x00"),
        "glued": glued(),
        "delimiters": st.integers(1, 4).map(lambda k: b"\x00" * k),
    }
