"""Python and the firmware's C++ codec (through ctypes) agree on every message.

Each way, for every message type: Python encodes and C++ decodes the same values and
seq; C++ encodes (tilde_encode, from flat values) and Python decodes the same
message; and the two encoders produce byte-identical frames.
"""

from __future__ import annotations

import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from native_codec import NativeCodec, NativeFrame
from strategies import MESSAGE_CLASSES, messages, seqs

from tilde_sdk.protocol import SCHEMA_HASH, Message, StreamDecoder, encode
from tilde_sdk.protocol.messages import MESSAGES

CLASS_IDS = [cls.NAME for cls in MESSAGE_CLASSES]


def _clean(frames: int, nbytes: int) -> dict[str, int]:
    out = dict.fromkeys(("short", "too_long", "cobs", "crc", "version", "unknown_id", "length"), 0)
    return {"bytes": nbytes, "frames": frames, **out}


def test_library_matches_this_schema(native: NativeCodec) -> None:
    assert native.schema_hash == SCHEMA_HASH
    assert native.max_values == max(len(cls().values()) for cls in MESSAGE_CLASSES)


@pytest.mark.parametrize("cls", MESSAGE_CLASSES, ids=CLASS_IDS)
@settings(max_examples=1000, deadline=None)
@given(data=st.data())
def test_python_encodes_cpp_decodes(native: NativeCodec, cls: type[Message], data: st.DataObject) -> None:
    msg = data.draw(messages(cls), label="message")
    seq = data.draw(seqs(), label="seq")
    wire = encode(msg, seq)
    with native.decoder() as dec:
        frames = dec.feed(wire)
        assert frames == [NativeFrame(cls.ID, seq, tuple(msg.values()))]
        assert frames[0].message() == msg
        assert dec.counters() == _clean(1, len(wire))


@pytest.mark.parametrize("cls", MESSAGE_CLASSES, ids=CLASS_IDS)
@settings(max_examples=1000, deadline=None)
@given(data=st.data())
def test_cpp_encodes_python_decodes(native: NativeCodec, cls: type[Message], data: st.DataObject) -> None:
    msg = data.draw(messages(cls), label="message")
    seq = data.draw(seqs(), label="seq")
    wire = native.encode_values(cls.ID, seq, msg.values())
    assert wire == encode(msg, seq), "the C++ and Python encoders produce different bytes"
    dec = StreamDecoder()
    packets = dec.feed(wire)
    assert len(packets) == 1
    assert packets[0].seq == seq
    assert type(packets[0].message) is cls
    assert packets[0].message == msg
    assert dec.counters.as_dict() == _clean(1, len(wire))


def _random_message(rng: random.Random, cls: type[Message]) -> Message:
    values: list[int] = []
    for f in cls.FIELDS:
        lo, hi = f.range
        for _ in range(f.count):
            r = rng.random()
            values.append(lo if r < 0.05 else hi if r < 0.1 else rng.randint(lo, hi))
    return cls.from_values(values)


@pytest.mark.parametrize("cls", MESSAGE_CLASSES, ids=CLASS_IDS)
def test_bulk_stream_both_ways(native: NativeCodec, cls: type[Message]) -> None:
    """2000 messages per type as one stream each way: one ctypes call decodes them all."""
    rng = random.Random(0x7117DE ^ cls.ID)
    batch = [(rng.randrange(0x10000), _random_message(rng, cls)) for _ in range(2000)]
    py_stream = b"".join(encode(m, s) for s, m in batch)
    cpp_stream = b"".join(native.encode_values(cls.ID, s, m.values()) for s, m in batch)
    assert cpp_stream == py_stream
    with native.decoder() as dec:
        got = dec.feed(py_stream)
        assert got == [NativeFrame(cls.ID, s, tuple(m.values())) for s, m in batch]
        assert dec.counters() == _clean(len(batch), len(py_stream))
    pdec = StreamDecoder()
    assert [(p.seq, p.message) for p in pdec.feed(cpp_stream)] == batch
    assert pdec.counters.as_dict() == _clean(len(batch), len(cpp_stream))


def test_mixed_stream_both_ways(native: NativeCodec) -> None:
    """Every type interleaved, fed to C++ in odd-sized chunks."""
    rng = random.Random(20240611)
    batch = [(rng.randrange(0x10000), _random_message(rng, rng.choice(MESSAGE_CLASSES))) for _ in range(3000)]
    stream = b"".join(encode(m, s) for s, m in batch)
    assert stream == b"".join(native.encode(m, s) for s, m in batch)
    got: list[NativeFrame] = []
    with native.decoder() as dec:
        pos = 0
        while pos < len(stream):
            n = rng.choice((1, 2, 3, 7, 31, 127, 128, 500))
            got += dec.feed(stream[pos : pos + n])
            pos += n
        assert dec.counters() == _clean(len(batch), len(stream))
    assert [(f.seq, f.message()) for f in got] == batch


@pytest.mark.parametrize("cls", MESSAGE_CLASSES, ids=CLASS_IDS)
@pytest.mark.parametrize("edge", ["min", "max"])
def test_range_ends_both_ways(native: NativeCodec, cls: type[Message], edge: str) -> None:
    """Every field at its type's minimum, or maximum (u64 above 2**63 crosses as int64)."""
    values = [f.range[0 if edge == "min" else 1] for f in cls.FIELDS for _ in range(f.count)]
    msg = cls.from_values(values)
    wire = native.encode(msg, 0xFFFF if edge == "max" else 0)
    assert wire == encode(msg, 0xFFFF if edge == "max" else 0)
    with native.decoder() as dec:
        (frame,) = dec.feed(wire)
        assert frame.values == tuple(values)
    (packet,) = StreamDecoder().feed(wire)
    assert packet.message == msg


@pytest.mark.parametrize("msg_id", sorted(MESSAGES))
def test_cpp_encoder_refuses_wrong_value_count(native: NativeCodec, msg_id: int) -> None:
    n = len(MESSAGES[msg_id]().values())
    for wrong in (n - 1, n + 1):
        with pytest.raises(ValueError, match="tilde_encode refused"):
            native.encode_values(msg_id, 0, [0] * wrong)


def test_cpp_encoder_refuses_unknown_id(native: NativeCodec) -> None:
    unknown = next(i for i in range(256) if i not in MESSAGES)
    with pytest.raises(ValueError, match="tilde_encode refused"):
        native.encode_values(unknown, 0, [0])
