"""Hand-written base classes for the generated messages."""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Any, ClassVar

_RANGES: dict[str, tuple[int, int]] = {
    "u8": (0, 0xFF),
    "i8": (-0x80, 0x7F),
    "u16": (0, 0xFFFF),
    "i16": (-0x8000, 0x7FFF),
    "u32": (0, 0xFFFFFFFF),
    "i32": (-0x80000000, 0x7FFFFFFF),
    "u64": (0, 0xFFFFFFFFFFFFFFFF),
    "i64": (-0x8000000000000000, 0x7FFFFFFFFFFFFFFF),
}


class FieldValueError(ValueError):
    """A message field holds a value its wire type cannot carry."""

    def __init__(self, message: str, field: str, value: Any, detail: str) -> None:
        super().__init__(f"{message}.{field} = {value!r}: {detail}")
        self.message = message
        self.field = field
        self.value = value


@dataclass(frozen=True, slots=True)
class FieldSpec:
    """One field of a message, as the schema defines it."""

    name: str
    type: str
    count: int
    unit: str
    enum: str | None
    bitfield: str | None

    @property
    def range(self) -> tuple[int, int]:
        return _RANGES[self.type]


@dataclass(frozen=True, slots=True)
class ParamSpec:
    """One CONFIG parameter: id, limits, default and unit."""

    name: str
    id: int
    boards: tuple[str, ...]
    per_joint: bool
    min: int
    max: int
    default: int | tuple[int, ...]
    unit: str
    read_only: bool
    doc: str
    write_modes: tuple[str, ...] = ()  # modes a CONFIG_SET may write it in; () = every mode
    limited_by: tuple[str, ...] = ()  # parameters its value is checked against
    values: tuple[int, ...] = ()  # the only values allowed in the range; () = any

    def default_for(self, index: int) -> int:
        return self.default[index] if isinstance(self.default, tuple) else self.default


@dataclass(frozen=True, slots=True)
class DecoderRule:
    """One of the decoder's checks: its name, the STATS counter it raises (None: none), what it means."""

    check: str
    counter: str | None
    doc: str


@dataclass(frozen=True, slots=True)
class BehaviourRule:
    """What a board answers one request in one mode (protocol/tilde.yaml, behaviour.requests)."""

    board: str
    mode: str
    request: str
    send: tuple[tuple[str, int], ...]  # the fields that matter; the rest 0
    reply: str  # a message name, or "none"
    error: str | None  # a NACK's Error name
    detail: int | str | None  # a NACK's detail: a number, or "=field" (the value sent in it)
    then: str | None  # the mode after, None: unchanged
    after: tuple[tuple[str, tuple[tuple[str, int], ...]], ...]  # requests sent first, in the mode
    fresh: bool  # needs a board with nothing stored


class Message:
    """Base of every generated message class."""

    __slots__ = ()

    ID: ClassVar[int]
    NAME: ClassVar[str]
    DIRS: ClassVar[tuple[str, ...]]
    PAYLOAD_SIZE: ClassVar[int]
    STRUCT: ClassVar[struct.Struct]
    FIELDS: ClassVar[tuple[FieldSpec, ...]]

    def pack(self) -> bytes:  # pragma: no cover - generated subclasses override
        raise NotImplementedError

    @classmethod
    def unpack(cls, payload: bytes) -> Message:  # pragma: no cover - generated subclasses override
        raise NotImplementedError

    def values(self) -> list[int]:
        """The fields flattened in schema order (arrays expanded)."""
        out: list[int] = []
        for f in self.FIELDS:
            v = getattr(self, f.name)
            if f.count == 1:
                out.append(v)
            else:
                out.extend(v)
        return out

    @classmethod
    def from_values(cls, values: list[int] | tuple[int, ...]) -> Message:
        """Builds a message from flat values in schema order."""
        args: list[Any] = []
        i = 0
        for f in cls.FIELDS:
            if f.count == 1:
                args.append(values[i])
            else:
                args.append(tuple(values[i : i + f.count]))
            i += f.count
        if i != len(values):
            raise ValueError(f"{cls.NAME} takes {i} values, got {len(values)}")
        return cls(*args)

    def field_error(self) -> FieldValueError:
        """Finds the first field that cannot be packed and says why."""
        for f in self.FIELDS:
            v = getattr(self, f.name)
            items = (v,) if f.count == 1 else v
            if f.count > 1 and (not isinstance(v, (tuple, list)) or len(v) != f.count):
                n = len(v) if isinstance(v, (tuple, list)) else "not a sequence"
                return FieldValueError(self.NAME, f.name, v, f"needs {f.count} values, got {n}")
            lo, hi = f.range
            for k, item in enumerate(items):
                where = f"{f.name}[{k}]" if f.count > 1 else f.name
                if isinstance(item, bool) or not isinstance(item, int):
                    return FieldValueError(self.NAME, where, item, f"{f.type} needs an int")
                if not lo <= item <= hi:
                    return FieldValueError(self.NAME, where, item, f"outside {f.type} range [{lo}, {hi}]")
        return FieldValueError(self.NAME, "?", None, "cannot be packed")
