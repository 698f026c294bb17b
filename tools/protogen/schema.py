"""Loads and validates the protocol schema, and computes its hash."""

from __future__ import annotations

import json
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .behaviour import Behaviour, BehaviourError, load_behaviour

# name -> (size in bytes, C++ type, struct format char, signed)
SCALARS: dict[str, tuple[int, str, str, bool]] = {
    "u8": (1, "uint8_t", "B", False),
    "i8": (1, "int8_t", "b", True),
    "u16": (2, "uint16_t", "H", False),
    "i16": (2, "int16_t", "h", True),
    "u32": (4, "uint32_t", "I", False),
    "i32": (4, "int32_t", "i", True),
    "u64": (8, "uint64_t", "Q", False),
    "i64": (8, "int64_t", "q", True),
}
HEADER_SIZE = 4  # version u8, msg_id u8, seq u16
CRC_SIZE = 2
DIRECTIONS = {"h2d", "d2h", "t2d"}
BOARDS = {"deltahand", "telehand"}


class SchemaError(ValueError):
    """The schema file is inconsistent; the message says where."""


@dataclass(frozen=True)
class Field:
    name: str
    type: str
    count: int
    unit: str
    doc: str
    enum: str | None
    bitfield: str | None

    @property
    def size(self) -> int:
        return SCALARS[self.type][0] * self.count

    @property
    def lo(self) -> int:
        bits = SCALARS[self.type][0] * 8
        return -(1 << (bits - 1)) if SCALARS[self.type][3] else 0

    @property
    def hi(self) -> int:
        bits = SCALARS[self.type][0] * 8
        return (1 << (bits - 1)) - 1 if SCALARS[self.type][3] else (1 << bits) - 1


@dataclass(frozen=True)
class Message:
    name: str
    id: int
    dirs: tuple[str, ...]
    doc: str
    fields: tuple[Field, ...]

    @property
    def payload_size(self) -> int:
        return sum(f.size for f in self.fields)

    @property
    def n_values(self) -> int:
        return sum(f.count for f in self.fields)

    @property
    def camel(self) -> str:
        return "".join(p.capitalize() for p in self.name.split("_"))


@dataclass(frozen=True)
class EnumValue:
    name: str
    value: int
    doc: str


@dataclass(frozen=True)
class Enum:
    name: str
    type: str
    doc: str
    values: tuple[EnumValue, ...]


@dataclass(frozen=True)
class Bitfield:
    name: str
    type: str
    doc: str
    bits: tuple[EnumValue, ...]


@dataclass(frozen=True)
class Param:
    name: str
    id: int
    boards: tuple[str, ...]
    per_joint: bool
    min: int
    max: int
    default: tuple[int, ...]  # one value, or one per joint
    unit: str
    read_only: bool
    doc: str
    write_modes: tuple[str, ...] = ()  # modes a CONFIG_SET may write it in; () = every mode
    limited_by: tuple[str, ...] = ()  # parameters its value is checked against
    values: tuple[int, ...] = ()  # the only values allowed in the range; () = any


@dataclass
class Schema:
    protocol_version: int
    max_payload: int
    twin_baud: int
    crc: str
    frame_doc: str
    header: list[dict[str, Any]]
    enums: list[Enum] = field(default_factory=list)
    bitfields: list[Bitfield] = field(default_factory=list)
    messages: list[Message] = field(default_factory=list)
    params: list[Param] = field(default_factory=list)
    n_joints: int = 12
    behaviour: Behaviour | None = None

    @property
    def max_frame(self) -> int:
        """Largest decoded frame: header + payload + CRC."""
        return HEADER_SIZE + self.max_payload + CRC_SIZE

    @property
    def max_encoded(self) -> int:
        """Largest COBS-encoded frame, without the delimiter."""
        n = self.max_frame
        return n + (n + 253) // 254

    def canonical(self) -> dict[str, Any]:
        """The wire-relevant content: everything but the docs."""
        return {
            "protocol_version": self.protocol_version,
            "max_payload": self.max_payload,
            "twin_baud": self.twin_baud,
            "crc": self.crc,
            "header": [(h["name"], h["type"]) for h in self.header],
            "enums": [(e.name, e.type, [(v.name, v.value) for v in e.values]) for e in self.enums],
            "bitfields": [(b.name, b.type, [(v.name, v.value) for v in b.bits]) for b in self.bitfields],
            "messages": [
                (m.name, m.id, list(m.dirs), [(f.name, f.type, f.count, f.unit, f.enum, f.bitfield) for f in m.fields])
                for m in self.messages
            ],
            "params": [
                (p.name, p.id, list(p.boards), p.per_joint, p.min, p.max, list(p.default), p.unit, p.read_only)
                + ((list(p.write_modes), list(p.limited_by), list(p.values)) if self.behaviour else ())
                for p in self.params
            ],
            **({"behaviour": self.behaviour.canonical()} if self.behaviour else {}),
        }

    @property
    def hash(self) -> int:
        text = json.dumps(self.canonical(), sort_keys=True, separators=(",", ":"))
        return zlib.crc32(text.encode("utf-8")) & 0xFFFFFFFF

    def enum(self, name: str) -> Enum:
        return next(e for e in self.enums if e.name == name)


def _req(d: dict[str, Any], key: str, where: str) -> Any:
    if key not in d:
        raise SchemaError(f"{where}: missing '{key}'")
    return d[key]


def _ident(name: Any, where: str) -> str:
    if not isinstance(name, str) or not name.replace("_", "").isalnum() or name[0].isdigit():
        raise SchemaError(f"{where}: '{name}' is not an identifier")
    return name


def load(path: Path) -> Schema:
    raw = yaml.safe_load(path.read_text(encoding="utf-8"))
    frame = _req(raw, "frame", "schema")
    s = Schema(
        protocol_version=int(_req(raw, "protocol_version", "schema")),
        max_payload=int(_req(raw, "max_payload", "schema")),
        twin_baud=int(_req(raw, "twin_baud", "schema")),
        crc=str(_req(frame, "crc", "frame")),
        frame_doc=str(frame.get("doc", "")).strip(),
        header=list(_req(frame, "header", "frame")),
    )
    if not 1 <= s.protocol_version <= 255:
        raise SchemaError("protocol_version must fit a u8 and not be 0")
    if s.crc != "CRC-16/CCITT-FALSE":
        raise SchemaError(f"frame.crc: only CRC-16/CCITT-FALSE is implemented, not {s.crc}")
    if not 1 <= s.max_payload <= 250:
        raise SchemaError("max_payload must be 1..250 (the length travels in a u8 on the firmware)")

    for name, e in (raw.get("enums") or {}).items():
        where = f"enum {name}"
        vals = tuple(
            EnumValue(_ident(v["name"], where), int(v["value"]), str(v.get("doc", "")))
            for v in _req(e, "values", where)
        )
        _unique([v.name for v in vals], where)
        _unique([v.value for v in vals], where)
        s.enums.append(Enum(_ident(name, where), str(_req(e, "type", where)), str(e.get("doc", "")), vals))
    for name, b in (raw.get("bitfields") or {}).items():
        where = f"bitfield {name}"
        btype = str(_req(b, "type", where))
        bits = tuple(
            EnumValue(_ident(v["name"], where), int(v["bit"]), str(v.get("doc", ""))) for v in _req(b, "bits", where)
        )
        _unique([v.name for v in bits], where)
        _unique([v.value for v in bits], where)
        for v in bits:
            if not 0 <= v.value < SCALARS[btype][0] * 8:
                raise SchemaError(f"{where}: bit {v.name}={v.value} does not fit {btype}")
        s.bitfields.append(Bitfield(_ident(name, where), btype, str(b.get("doc", "")), bits))
    enum_names = {e.name for e in s.enums}
    bitfield_names = {b.name for b in s.bitfields}
    for e in s.enums:
        if e.type not in SCALARS:
            raise SchemaError(f"enum {e.name}: unknown type {e.type}")

    for m in _req(raw, "messages", "schema"):
        where = f"message {m.get('name', '?')}"
        fields = []
        for f in _req(m, "fields", where):
            fw = f"{where}.{f.get('name', '?')}"
            ftype = str(_req(f, "type", fw))
            if ftype not in SCALARS:
                raise SchemaError(f"{fw}: unknown type '{ftype}' (known: {', '.join(SCALARS)})")
            count = int(f.get("count", 1))
            if count < 1:
                raise SchemaError(f"{fw}: count must be >= 1")
            en, bf = f.get("enum"), f.get("bitfield")
            if en is not None and en not in enum_names:
                raise SchemaError(f"{fw}: unknown enum {en}")
            if en is not None and s.enum(en).type != ftype:
                raise SchemaError(f"{fw}: enum {en} is {s.enum(en).type}, field is {ftype}")
            if bf is not None and bf not in bitfield_names:
                raise SchemaError(f"{fw}: unknown bitfield {bf}")
            fields.append(
                Field(_ident(f["name"], fw), ftype, count, str(f.get("unit", "")), str(f.get("doc", "")), en, bf)
            )
        _unique([f.name for f in fields], where)
        dirs = tuple(m.get("dir", []))
        if not dirs or not set(dirs) <= DIRECTIONS:
            raise SchemaError(f"{where}: dir must be a non-empty subset of {sorted(DIRECTIONS)}")
        msg = Message(
            _ident(m["name"], where), int(_req(m, "id", where)), dirs, str(m.get("doc", "")).strip(), tuple(fields)
        )
        if not 1 <= msg.id <= 255:
            raise SchemaError(f"{where}: id must be 1..255")
        if msg.payload_size > s.max_payload:
            raise SchemaError(f"{where}: payload {msg.payload_size} B exceeds max_payload {s.max_payload}")
        s.messages.append(msg)
    _unique([m.name for m in s.messages], "messages")
    _unique(
        [m.camel for m in s.messages] + sorted(enum_names | bitfield_names), "type names (messages, enums, bitfields)"
    )
    _unique([m.id for m in s.messages], "message ids")

    for p in raw.get("params") or []:
        where = f"param {p.get('name', '?')}"
        per_joint = bool(p.get("per_joint", False))
        default = p.get("default", 0)
        defaults = tuple(int(v) for v in default) if isinstance(default, list) else (int(default),)
        if isinstance(default, list) and (not per_joint or len(defaults) != s.n_joints):
            raise SchemaError(f"{where}: a list default needs per_joint and {s.n_joints} values")
        param = Param(
            _ident(p["name"], where),
            int(_req(p, "id", where)),
            tuple(_req(p, "boards", where)),
            per_joint,
            int(_req(p, "min", where)),
            int(_req(p, "max", where)),
            defaults,
            str(p.get("unit", "")),
            bool(p.get("read_only", False)),
            str(p.get("doc", "")),
            tuple(str(m) for m in p.get("write_modes", [])),
            tuple(str(x) for x in p.get("limited_by", [])),
            tuple(int(v) for v in p.get("values", [])),
        )
        if not set(param.boards) <= BOARDS:
            raise SchemaError(f"{where}: boards must be a subset of {sorted(BOARDS)}")
        if not -(2**31) <= param.min <= param.max < 2**31:
            raise SchemaError(f"{where}: need min <= max within i32")
        for d in param.default:
            if not param.min <= d <= param.max:
                raise SchemaError(f"{where}: default {d} outside [{param.min}, {param.max}]")
        if not 1 <= param.id <= 0xFFFF:
            raise SchemaError(f"{where}: id must fit a u16 and not be 0")
        s.params.append(param)
    _unique([p.name for p in s.params], "params")
    _unique([p.id for p in s.params], "param ids")
    modes = {v.name for v in s.enum("Mode").values}
    names = {p.name for p in s.params}
    for p in s.params:
        if not set(p.write_modes) <= modes:
            raise SchemaError(f"param {p.name}: write_modes {sorted(set(p.write_modes) - modes)} are not Mode values")
        if not set(p.limited_by) <= names:
            raise SchemaError(f"param {p.name}: limited_by {sorted(set(p.limited_by) - names)} are not parameters")
        if any(not p.min <= v <= p.max for v in p.values):
            raise SchemaError(f"param {p.name}: values outside [{p.min}, {p.max}]")
    if "behaviour" in raw:
        try:
            s.behaviour = load_behaviour(raw["behaviour"], s)
        except BehaviourError as exc:
            raise SchemaError(str(exc)) from exc
    return s


def _unique(items: list[Any], where: str) -> None:
    seen: set[Any] = set()
    for i in items:
        if i in seen:
            raise SchemaError(f"{where}: duplicate {i!r}")
        seen.add(i)
