"""Hostile byte streams into both decoders, which must agree exactly.

Random bytes, frame-shaped junk and mutated valid streams (bit flips, byte drops and
insertions, truncation, garbage and oversize runs, stray delimiters) are fed in
random chunk splits (different splits for each decoder: the outcome may not depend
on them) to the Python StreamDecoder and to the firmware's (via ctypes). Neither may
raise, neither may accept a frame that was not sent, and both must deliver the same
frames in the same order with the same counters.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import pytest
from cobs import cobs
from hypothesis import given, settings
from hypothesis import strategies as st
from native_codec import NativeCodec
from strategies import MESSAGE_CLASSES, packets

from tilde_sdk.protocol import Message, StreamDecoder, crc16, encode
from tilde_sdk.protocol.messages import MAX_FRAME, MESSAGES, PROTOCOL_VERSION

Key = tuple[int, int, tuple[int, ...]]  # (msg_id, seq, flat values)

GOLDEN: dict[str, Any] = json.loads((Path(__file__).resolve().parents[2] / "protocol" / "golden.json").read_text())
IDS = sorted(MESSAGES)
UNKNOWN_IDS = [i for i in range(256) if i not in MESSAGES]


def key_of(msg: Message, seq: int) -> Key:
    return (msg.ID, seq, tuple(msg.values()))


def split(data: bytes, cuts: Iterable[int]) -> list[bytes]:
    """Cuts data into consecutive chunks of the given sizes; the rest is the last chunk."""
    out: list[bytes] = []
    pos = 0
    for n in cuts:
        if pos >= len(data):
            break
        out.append(data[pos : pos + n])
        pos += n
    if pos < len(data):
        out.append(data[pos:])
    return out


def run_python(chunks: list[bytes]) -> tuple[list[Key], dict[str, int]]:
    dec = StreamDecoder()
    got: list[Key] = []
    for c in chunks:
        got += [key_of(p.message, p.seq) for p in dec.feed(c)]
    return got, dec.counters.as_dict()


def run_cpp(native: NativeCodec, chunks: list[bytes]) -> tuple[list[Key], dict[str, int]]:
    with native.decoder() as dec:
        got: list[Key] = []
        for c in chunks:
            got += [(f.msg_id, f.seq, f.values) for f in dec.feed(c)]
        return got, dec.counters()


def check_agree(native: NativeCodec, stream: bytes, py_cuts: list[int], cpp_cuts: list[int], sent: set[Key]) -> None:
    py_frames, py_counters = run_python(split(stream, py_cuts))
    cpp_frames, cpp_counters = run_cpp(native, split(stream, cpp_cuts))
    forged = [k for k in py_frames + cpp_frames if k not in sent]
    assert not forged, f"accepted a frame that was never sent: {forged[:3]}"
    assert py_frames == cpp_frames, "Python and C++ decoders delivered different frames"
    assert py_counters == cpp_counters, "Python and C++ decoders counted differently"
    assert py_counters["bytes"] == len(stream)
    assert py_counters["frames"] == len(py_frames)
    # Every non-empty delimited segment is either a frame or exactly one error.
    segments = sum(1 for s in stream.split(b"\x00")[:-1] if s)
    assert py_counters["frames"] + sum(v for k, v in py_counters.items() if k not in ("bytes", "frames")) == segments


# --- strategies ------------------------------------------------------------------

# Chunk sizes; 0 feeds an empty chunk, which must change nothing.
chunk_cuts = st.lists(
    st.one_of(st.integers(0, 8), st.integers(1, 200), st.sampled_from([1, 127, 128, 129, 255, 256])), max_size=40
)


@st.composite
def raw_frame(draw: st.DrawFn) -> tuple[bytes, Key | None]:
    """One frame-shaped thing: mostly well formed, sometimes with a wrong version, id,
    length or CRC, or too long. Returns the wire bytes and the key if it is valid."""
    version = draw(st.sampled_from([PROTOCOL_VERSION] * 6 + [0, PROTOCOL_VERSION + 1, 0xFF]))
    msg_id = draw(st.one_of(st.sampled_from(IDS), st.sampled_from(UNKNOWN_IDS)))
    seq = draw(st.integers(0, 0xFFFF))
    size = MESSAGES[msg_id].PAYLOAD_SIZE if msg_id in MESSAGES else 3
    n = draw(st.one_of(st.just(size), st.just(size), st.sampled_from([0, size - 1, size + 1]), st.integers(0, 130)))
    n = max(n, 0)
    payload = draw(st.binary(min_size=n, max_size=n))
    body = struct.pack("<BBH", version, msg_id, seq) + payload
    crc = crc16(body)
    if draw(st.integers(0, 9)) == 0:
        crc ^= draw(st.integers(1, 0xFFFF))
    raw = body + crc.to_bytes(2, "little")
    wire = bytes(cobs.encode(raw)) + b"\x00"
    ok = (
        version == PROTOCOL_VERSION
        and msg_id in MESSAGES
        and n == MESSAGES[msg_id].PAYLOAD_SIZE
        and crc == crc16(body)
        and len(raw) <= MAX_FRAME
    )
    return wire, (key_of(MESSAGES[msg_id].unpack(payload), seq) if ok else None)


@st.composite
def mutated_stream(draw: st.DrawFn) -> tuple[bytes, set[Key]]:
    """Valid frames back to back, then damaged by a handful of mutations."""
    sent = draw(st.lists(packets(), min_size=1, max_size=10))
    stream = bytearray(b"".join(encode(m, s) for s, m in sent))
    n_ops = draw(st.integers(1, 6))
    for _ in range(n_ops):
        op = draw(st.sampled_from(["flip", "drop", "insert", "truncate", "garbage", "oversize", "zero", "dup"]))
        pos = draw(st.integers(0, max(len(stream), 1))) % (len(stream) + 1)
        if op == "flip" and stream:
            i = min(pos, len(stream) - 1)
            stream[i] ^= 1 << draw(st.integers(0, 7))
        elif op == "drop":
            del stream[pos : pos + draw(st.integers(1, 4))]
        elif op == "insert":
            stream[pos:pos] = draw(st.binary(min_size=1, max_size=4))
        elif op == "truncate":
            del stream[pos:]
        elif op == "garbage":
            stream[pos:pos] = draw(st.binary(min_size=1, max_size=80))
        elif op == "oversize":
            n = draw(st.integers(MAX_FRAME - 2, 600))
            fill = draw(
                st.one_of(st.integers(1, 255).map(lambda b: bytes([b]) * 600), st.just(bytes(range(1, 256)) * 3))
            )
            stream[pos:pos] = fill[:n]
        elif op == "zero":
            stream[pos:pos] = b"\x00"
        elif op == "dup" and stream:
            end = min(len(stream), pos + draw(st.integers(1, 60)))
            stream[pos:pos] = stream[pos:end]
    return bytes(stream), {key_of(m, s) for s, m in sent}


zero_heavy_bytes = st.lists(
    st.one_of(st.just(0), st.sampled_from([1, 2, 3, 4, 5, 6, 7, 0xFE, 0xFF]), st.integers(0, 255)), max_size=700
).map(bytes)


# --- property tests --------------------------------------------------------------


@settings(max_examples=1500, deadline=None)
@given(stream=mutated_stream(), py_cuts=chunk_cuts, cpp_cuts=chunk_cuts)
def test_mutated_streams(
    native: NativeCodec, stream: tuple[bytes, set[Key]], py_cuts: list[int], cpp_cuts: list[int]
) -> None:
    data, sent = stream
    check_agree(native, data, py_cuts, cpp_cuts, sent)


@settings(max_examples=1000, deadline=None)
@given(
    data=st.one_of(st.binary(max_size=700), st.binary(min_size=120, max_size=700), zero_heavy_bytes),
    py_cuts=chunk_cuts,
    cpp_cuts=chunk_cuts,
)
def test_random_bytes(native: NativeCodec, data: bytes, py_cuts: list[int], cpp_cuts: list[int]) -> None:
    check_agree(native, data, py_cuts, cpp_cuts, set())


@settings(max_examples=1000, deadline=None)
@given(
    frames=st.lists(st.one_of(raw_frame(), st.binary(max_size=20).map(lambda b: (b, None))), max_size=12),
    py_cuts=chunk_cuts,
    cpp_cuts=chunk_cuts,
)
def test_frame_shaped_junk(
    native: NativeCodec, frames: list[tuple[bytes, Key | None]], py_cuts: list[int], cpp_cuts: list[int]
) -> None:
    stream = b"".join(w for w, _ in frames)
    sent = {k for _, k in frames if k is not None}
    check_agree(native, stream, py_cuts, cpp_cuts, sent)


@settings(max_examples=300, deadline=None)
@given(sent=st.lists(packets(), max_size=20), py_cuts=chunk_cuts, cpp_cuts=chunk_cuts)
def test_clean_streams_deliver_everything(
    native: NativeCodec, sent: list[tuple[int, Message]], py_cuts: list[int], cpp_cuts: list[int]
) -> None:
    stream = b"".join(encode(m, s) for s, m in sent)
    want = [key_of(m, s) for s, m in sent]
    assert run_python(split(stream, py_cuts))[0] == want
    assert run_cpp(native, split(stream, cpp_cuts))[0] == want
    check_agree(native, stream, py_cuts, cpp_cuts, set(want))


# --- deterministic cases ---------------------------------------------------------

_GARBAGE = {
    "no_zero_600": bytes((i % 255) + 1 for i in range(600)),
    "no_zero_127": b"\x7f" * 127,
    "no_zero_128": b"\x80" * 128,
    "ff_run_300": b"\xff" * 300,
    "with_zeros": bytes([0x42, 0x00, 0x13, 0x99, 0x00, 0x05, 0x01]),
    "truncated_frame": encode(MESSAGE_CLASSES[0](), 7)[:-3],
    "bad_cobs_code": b"\x09\x11\x22",
    "lone_code": b"\x01",
}


def _pinned_frame() -> tuple[bytes, Key]:
    cls = next(c for c in MESSAGE_CLASSES if len(c().values()) > 2)
    msg = cls.from_values([(i * 37 + 1) % 200 for i in range(len(cls().values()))])
    return encode(msg, 0xBEEF), key_of(msg, 0xBEEF)


@pytest.mark.parametrize("garbage", list(_GARBAGE.values()), ids=list(_GARBAGE))
@pytest.mark.parametrize("chunk", [1, 3, 64, 10_000])
def test_garbage_then_valid_frame(native: NativeCodec, garbage: bytes, chunk: int) -> None:
    """Garbage, a delimiter (a sender's resync 0x00), then a frame: the frame arrives,
    and the garbage costs exactly the segments it forms."""
    wire, key = _pinned_frame()
    stream = garbage + b"\x00" + wire
    cuts = [chunk] * (len(stream) // chunk + 1)
    py_frames, py_counters = run_python(split(stream, cuts))
    cpp_frames, cpp_counters = run_cpp(native, split(stream, cuts))
    assert py_frames == [key]
    assert cpp_frames == [key]
    assert py_counters == cpp_counters
    assert py_counters["bytes"] == len(stream)
    errors = sum(v for k, v in py_counters.items() if k not in ("bytes", "frames"))
    assert errors == sum(1 for s in garbage.split(b"\x00") if s)


@pytest.mark.parametrize("garbage", list(_GARBAGE.values()), ids=list(_GARBAGE))
@pytest.mark.parametrize("chunk", [1, 64, 10_000])
def test_garbage_costs_at_most_the_frame_it_hits(native: NativeCodec, garbage: bytes, chunk: int) -> None:
    """Garbage with no delimiter after it spoils the frame it runs into, never the next."""
    wire, key = _pinned_frame()
    stream = garbage + wire + wire
    cuts = [chunk] * (len(stream) // chunk + 1)
    py = run_python(split(stream, cuts))
    cpp = run_cpp(native, split(stream, cuts))
    assert py == cpp
    assert py[0] == [key]


def test_empty_frames_are_ignored(native: NativeCodec) -> None:
    wire, key = _pinned_frame()
    stream = b"\x00" * 5 + wire + b"\x00" * 3 + wire
    for cuts in ([len(stream)], [1] * len(stream)):
        py_frames, py_counters = run_python(split(stream, cuts))
        cpp_frames, cpp_counters = run_cpp(native, split(stream, cuts))
        assert py_frames == cpp_frames == [key, key]
        assert py_counters == cpp_counters
        assert py_counters["frames"] == 2 and py_counters["bytes"] == len(stream)
        assert sum(py_counters.values()) == len(stream) + 2


@pytest.mark.parametrize("vec", GOLDEN["rejects"], ids=lambda v: v["name"])
def test_golden_rejects_agree(native: NativeCodec, vec: dict[str, str]) -> None:
    wire = bytes.fromhex(vec["wire"])
    frame, key = _pinned_frame()
    for cuts in ([len(wire) + len(frame)], [1] * (len(wire) + len(frame))):
        py_frames, py_counters = run_python(split(wire + frame, cuts))
        cpp_frames, cpp_counters = run_cpp(native, split(wire + frame, cuts))
        assert py_frames == cpp_frames == [key]
        assert py_counters == cpp_counters
        assert py_counters[vec["error"]] == 1
        assert sum(py_counters.values()) - py_counters["bytes"] == 2


_ZERO_PATTERNS: dict[str, list[int]] = {
    "none": [],
    "first": [0],
    "last": [-1],
    "last_two": [-2, -1],
    "second_last": [-2],
    "every_17": list(range(0, 300, 17)),
    "at_max_minus_1": [MAX_FRAME - 1],
    "at_max": [MAX_FRAME],
}


@pytest.mark.parametrize("decoded_len", [MAX_FRAME - 1, MAX_FRAME, MAX_FRAME + 1, MAX_FRAME + 2, 253, 254, 255])
@pytest.mark.parametrize("zeros", list(_ZERO_PATTERNS.values()), ids=list(_ZERO_PATTERNS))
def test_size_boundary(native: NativeCodec, decoded_len: int, zeros: list[int]) -> None:
    """At MAX_FRAME decoded bytes a frame is judged on its content; one more and it is
    too long, whatever its COBS looks like (where the zeros fall, a truncated last
    block). Both decoders draw the line in the same place, however the bytes are split."""
    raw = bytearray((i % 251) + 1 for i in range(decoded_len))
    for z in zeros:
        if -decoded_len <= z < decoded_len:
            raw[z] = 0
    wire = bytes(cobs.encode(bytes(raw))) + b"\x00"
    truncated = wire[:-3] + b"\x00"  # drops bytes of the last block: it runs past the delimiter
    for stream in (wire, truncated, wire + wire):
        for cuts in ([len(stream)], [1] * len(stream), [100, 27, 1, 200]):
            py = run_python(split(stream, cuts))
            cpp = run_cpp(native, split(stream, cuts))
            assert py == cpp
            assert py[0] == []
    _, py_counters = run_python([wire])
    assert py_counters["too_long" if decoded_len > MAX_FRAME else "crc"] == 1
