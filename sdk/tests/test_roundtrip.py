"""Every message round-trips through the Python codec, and bad values are refused by name."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import MESSAGE_CLASSES, messages, out_of_range, seqs

from tilde_sdk.protocol import FieldValueError, Message, StreamDecoder, encode
from tilde_sdk.protocol.messages import MAX_ENCODED

CLASS_IDS = [cls.NAME for cls in MESSAGE_CLASSES]


@pytest.mark.parametrize("cls", MESSAGE_CLASSES, ids=CLASS_IDS)
@settings(max_examples=1000, deadline=None)
@given(data=st.data())
def test_roundtrip(cls: type[Message], data: st.DataObject) -> None:
    msg = data.draw(messages(cls), label="message")
    seq = data.draw(seqs(), label="seq")
    wire = encode(msg, seq)
    assert wire[-1] == 0 and 0 not in wire[:-1]
    assert len(wire) <= MAX_ENCODED + 1
    dec = StreamDecoder()
    packets = dec.feed(wire)
    assert len(packets) == 1
    assert packets[0].seq == seq
    assert type(packets[0].message) is cls
    assert packets[0].message == msg
    assert packets[0].message.values() == msg.values()
    assert cls.from_values(msg.values()) == msg
    assert dec.counters.as_dict() == {
        "bytes": len(wire),
        "frames": 1,
        "short": 0,
        "too_long": 0,
        "cobs": 0,
        "crc": 0,
        "version": 0,
        "unknown_id": 0,
        "length": 0,
    }


@pytest.mark.parametrize("cls", MESSAGE_CLASSES, ids=CLASS_IDS)
@settings(max_examples=200, deadline=None)
@given(data=st.data())
def test_out_of_range_field_is_named(cls: type[Message], data: st.DataObject) -> None:
    msg, where = data.draw(out_of_range(cls), label="bad message")
    with pytest.raises(FieldValueError) as info:
        msg.pack()
    assert info.value.field == where
    assert info.value.message == cls.NAME
    assert f"{cls.NAME}.{where} = " in str(info.value)
    with pytest.raises(FieldValueError):
        encode(msg, 0)


ARRAY_CLASSES = [c for c in MESSAGE_CLASSES if any(f.count > 1 for f in c.FIELDS)]


@pytest.mark.parametrize("cls", ARRAY_CLASSES, ids=[c.NAME for c in ARRAY_CLASSES])
def test_wrong_array_length_is_named(cls: type[Message]) -> None:
    spec = next(f for f in cls.FIELDS if f.count > 1)
    for n in (spec.count - 1, spec.count + 1):
        msg = cls()
        setattr(msg, spec.name, (0,) * n)
        with pytest.raises(FieldValueError) as info:
            msg.pack()
        assert info.value.field == spec.name
        assert f"needs {spec.count} values, got {n}" in str(info.value)


@pytest.mark.parametrize("cls", MESSAGE_CLASSES, ids=CLASS_IDS)
def test_non_int_field_is_named(cls: type[Message]) -> None:
    spec = next(f for f in cls.FIELDS if f.count == 1) if any(f.count == 1 for f in cls.FIELDS) else None
    if spec is None:
        spec = cls.FIELDS[0]
        msg = cls()
        setattr(msg, spec.name, ("x",) * spec.count)
        where = f"{spec.name}[0]"
    else:
        msg = cls()
        setattr(msg, spec.name, "x")
        where = spec.name
    with pytest.raises(FieldValueError) as info:
        msg.pack()
    assert info.value.field == where
    assert "needs an int" in str(info.value)


@pytest.mark.parametrize("seq", [-1, 0x10000])
def test_seq_out_of_range_is_refused(seq: int) -> None:
    with pytest.raises(ValueError, match="seq"):
        encode(MESSAGE_CLASSES[0](), seq)
