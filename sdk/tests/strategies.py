"""Hypothesis strategies built from the generated messages' FIELDS specs.

Every field gets integers over its whole wire type's range (enum and bitfield
fields included: the wire carries any value, the board validates), with the range
ends and zero drawn often, and array fields get exactly `count` of them.
"""

from __future__ import annotations

import struct

from hypothesis import strategies as st

from tilde_sdk.protocol import FieldSpec, Message
from tilde_sdk.protocol.messages import MESSAGES

MESSAGE_CLASSES: tuple[type[Message], ...] = tuple(MESSAGES[k] for k in sorted(MESSAGES))


_FORMATS = {"u8": "B", "i8": "b", "u16": "H", "i16": "h", "u32": "I", "i32": "i", "u64": "Q", "i64": "q"}


def type_range(type_name: str) -> tuple[int, int]:
    return FieldSpec("x", type_name, 1, "", None, None).range


def type_edges(type_name: str) -> list[int]:
    lo, hi = type_range(type_name)
    return sorted({lo, lo + 1, hi - 1, hi, 0, 1})  # every wire type spans at least 0..255


def type_ints(type_name: str) -> st.SearchStrategy[int]:
    """Integers of one wire type. Hypothesis already draws the range ends and their
    neighbours (~5%), zero and other "nasty" constants (~5%) more often than chance."""
    lo, hi = type_range(type_name)
    return st.integers(lo, hi)


def type_arrays(type_name: str, count: int) -> st.SearchStrategy[tuple[int, ...]]:
    """Exactly `count` integers of one wire type.

    Drawn as raw little-endian bytes (one draw for the whole array: 3-4x faster than
    `count` integer draws, and still the whole range), then up to three elements are
    set to range edges.
    """
    fmt = struct.Struct(f"<{count}{_FORMATS[type_name]}")
    patch = st.tuples(st.integers(0, count - 1), st.sampled_from(type_edges(type_name)))

    def build(args: tuple[bytes, list[tuple[int, int]]]) -> tuple[int, ...]:
        raw, patches = args
        items = list(fmt.unpack(raw))
        for k, v in patches:
            items[k] = v
        return tuple(items)

    return st.tuples(st.binary(min_size=fmt.size, max_size=fmt.size), st.lists(patch, max_size=3)).map(build)


def field_values(spec: FieldSpec) -> st.SearchStrategy[int] | st.SearchStrategy[tuple[int, ...]]:
    """One field's value: an int, or a tuple of exactly `count` ints."""
    if spec.count == 1:
        return type_ints(spec.type)
    return type_arrays(spec.type, spec.count)


_MESSAGE_STRATEGIES: dict[type[Message], st.SearchStrategy[Message]] = {}


def messages(cls: type[Message]) -> st.SearchStrategy[Message]:
    """Any instance of one message class (cached: tests draw from it thousands of times)."""
    strategy = _MESSAGE_STRATEGIES.get(cls)
    if strategy is None:
        strategy = st.tuples(*(field_values(f) for f in cls.FIELDS)).map(lambda args: cls(*args))
        _MESSAGE_STRATEGIES[cls] = strategy
    return strategy


def any_message() -> st.SearchStrategy[Message]:
    """An instance of any message class."""
    return st.one_of(*(messages(cls) for cls in MESSAGE_CLASSES))


def seqs() -> st.SearchStrategy[int]:
    return type_ints("u16")


def packets(cls: type[Message] | None = None) -> st.SearchStrategy[tuple[int, Message]]:
    """(seq, message) pairs, of one class or of any."""
    return st.tuples(seqs(), messages(cls) if cls is not None else any_message())


def _outside(type_name: str) -> st.SearchStrategy[int]:
    lo, hi = type_range(type_name)
    return st.one_of(
        st.sampled_from([lo - 1, hi + 1]),
        st.integers(max_value=lo - 1),
        st.integers(min_value=hi + 1),
    )


@st.composite
def out_of_range(draw: st.DrawFn, cls: type[Message]) -> tuple[Message, str]:
    """A message with exactly one value outside its field's range, and that value's
    name as FieldValueError reports it (`field` or `field[index]`)."""
    msg = draw(messages(cls))
    spec = draw(st.sampled_from(cls.FIELDS))
    bad = draw(_outside(spec.type))
    if spec.count == 1:
        where = spec.name
        value: int | tuple[int, ...] = bad
    else:
        k = draw(st.integers(0, spec.count - 1))
        where = f"{spec.name}[{k}]"
        items = list(getattr(msg, spec.name))
        items[k] = bad
        value = tuple(items)
    setattr(msg, spec.name, value)
    return msg, where
