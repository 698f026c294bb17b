"""Hypothesis strategies built from the generated messages' FIELDS specs.

Every field gets integers over its whole wire type's range (enum and bitfield
fields included: the wire carries any value, the board validates), with the range
ends and zero drawn often, and array fields get exactly `count` of them.
"""

from __future__ import annotations

from hypothesis import strategies as st

from tilde_sdk.protocol import FieldSpec, Message
from tilde_sdk.protocol.messages import MESSAGES

MESSAGE_CLASSES: tuple[type[Message], ...] = tuple(MESSAGES[k] for k in sorted(MESSAGES))


def type_ints(type_name: str) -> st.SearchStrategy[int]:
    """Integers of one wire type, edges weighted."""
    lo, hi = FieldSpec("x", type_name, 1, "", None, None).range
    edges = sorted({lo, lo + 1, hi - 1, hi, 0, 1})  # every wire type spans at least 0..255
    return st.one_of(st.sampled_from(edges), st.integers(lo, hi))


def field_values(spec: FieldSpec) -> st.SearchStrategy[int] | st.SearchStrategy[tuple[int, ...]]:
    """One field's value: an int, or a tuple of exactly `count` ints."""
    ints = type_ints(spec.type)
    if spec.count == 1:
        return ints
    return st.lists(ints, min_size=spec.count, max_size=spec.count).map(tuple)


def messages(cls: type[Message]) -> st.SearchStrategy[Message]:
    """Any instance of one message class."""
    return st.tuples(*(field_values(f) for f in cls.FIELDS)).map(lambda args: cls(*args))


def any_message() -> st.SearchStrategy[Message]:
    """An instance of any message class."""
    return st.one_of(*(messages(cls) for cls in MESSAGE_CLASSES))


def seqs() -> st.SearchStrategy[int]:
    return type_ints("u16")


def packets(cls: type[Message] | None = None) -> st.SearchStrategy[tuple[int, Message]]:
    """(seq, message) pairs, of one class or of any."""
    return st.tuples(seqs(), messages(cls) if cls is not None else any_message())


def _outside(type_name: str) -> st.SearchStrategy[int]:
    lo, hi = FieldSpec("x", type_name, 1, "", None, None).range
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
