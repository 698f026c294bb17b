"""Typed ctypes wrapper over libtilde_proto_host.so (firmware/test/native/proto_host.cpp).

The library exposes the firmware's own encoder and streaming decoder, so the tests
can push every message across the language boundary in both directions. Values
cross as flat int64 arrays in schema order (arrays expanded); u64 fields, which
int64 cannot hold above 2**63 - 1, are converted here.
"""

from __future__ import annotations

import ctypes
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

from tilde_sdk.protocol import Message
from tilde_sdk.protocol.messages import MESSAGES

COUNTER_NAMES = ("bytes", "frames", "short", "too_long", "cobs", "crc", "version", "unknown_id", "length")

_U8P = ctypes.POINTER(ctypes.c_uint8)
_U16P = ctypes.POINTER(ctypes.c_uint16)
_I32P = ctypes.POINTER(ctypes.c_int32)
_I64P = ctypes.POINTER(ctypes.c_int64)
_U32P = ctypes.POINTER(ctypes.c_uint32)

# Smallest possible wire frame: 4-byte header + 2-byte CRC, COBS adds 1, plus the
# delimiter. Bounds how many frames one feed() can deliver.
_MIN_WIRE_FRAME = 8
_WIRE_CAP = 256


def _flat_types(cls: type[Message]) -> tuple[str, ...]:
    out: list[str] = []
    for f in cls.FIELDS:
        out.extend([f.type] * f.count)
    return tuple(out)


_TYPES: dict[int, tuple[str, ...]] = {msg_id: _flat_types(cls) for msg_id, cls in MESSAGES.items()}


def to_c_values(msg_id: int, values: Sequence[int]) -> list[int]:
    """Python values to the int64 the C ABI takes (u64 above 2**63 - 1 wraps)."""
    types = _TYPES.get(msg_id)
    if types is None or len(types) != len(values):
        return list(values)  # the C side refuses it; let it say so
    return [v - (1 << 64) if t == "u64" and v >= 1 << 63 else v for t, v in zip(types, values, strict=True)]


def from_c_values(msg_id: int, values: Sequence[int]) -> list[int]:
    """int64 values from the C ABI back to Python values (u64 fields unsigned again)."""
    types = _TYPES[msg_id]
    return [v & 0xFFFFFFFFFFFFFFFF if t == "u64" else v for t, v in zip(types, values, strict=True)]


@dataclass(frozen=True)
class NativeFrame:
    """One frame delivered by the C++ decoder: id, seq and flat values (Python form)."""

    msg_id: int
    seq: int
    values: tuple[int, ...]

    def message(self) -> Message:
        return MESSAGES[self.msg_id].from_values(self.values)


class NativeDecoder:
    """The firmware's StreamDecoder; its state persists across feed() calls."""

    def __init__(self, codec: NativeCodec) -> None:
        self._codec = codec
        self._lib = codec.lib
        self._handle: int | None = self._lib.tilde_decoder_new()
        if not self._handle:
            raise MemoryError("tilde_decoder_new failed")

    def feed(self, data: bytes) -> list[NativeFrame]:
        """Feeds bytes; returns every frame they complete, in order."""
        if self._handle is None:
            raise ValueError("decoder is closed")
        stride = self._codec.max_values
        cap = len(data) // _MIN_WIRE_FRAME + 1
        ids = (ctypes.c_uint8 * cap)()
        seqs = (ctypes.c_uint16 * cap)()
        counts = (ctypes.c_int32 * cap)()
        values = (ctypes.c_int64 * (cap * stride))()
        before = self.counters()["frames"]
        n = self._lib.tilde_decoder_feed(self._handle, data, len(data), ids, seqs, counts, values, cap)
        if self.counters()["frames"] - before != n:
            raise AssertionError(f"C++ decoder delivered more than {cap} frames from {len(data)} bytes")
        out: list[NativeFrame] = []
        for k in range(n):
            count = counts[k]
            if count < 0:
                raise AssertionError(f"C++ decoder delivered id 0x{ids[k]:02X} that reflect_unpack rejects")
            raw = values[k * stride : k * stride + count]
            out.append(NativeFrame(ids[k], seqs[k], tuple(from_c_values(ids[k], raw))))
        return out

    def counters(self) -> dict[str, int]:
        """bytes, frames and every error counter, named as DecodeCounters' fields."""
        if self._handle is None:
            raise ValueError("decoder is closed")
        buf = (ctypes.c_uint32 * len(COUNTER_NAMES))()
        self._lib.tilde_decoder_counters(self._handle, buf)
        return dict(zip(COUNTER_NAMES, buf, strict=True))

    def close(self) -> None:
        if self._handle is not None:
            self._lib.tilde_decoder_free(self._handle)
            self._handle = None

    def __enter__(self) -> NativeDecoder:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def __del__(self) -> None:
        self.close()


class NativeCodec:
    """The C ABI of libtilde_proto_host: encoder, decoders, schema hash."""

    def __init__(self, path: Path) -> None:
        self.path = path
        lib: Any = ctypes.CDLL(str(path))
        lib.tilde_schema_hash.argtypes = []
        lib.tilde_schema_hash.restype = ctypes.c_uint32
        lib.tilde_max_values.argtypes = []
        lib.tilde_max_values.restype = ctypes.c_uint32
        lib.tilde_encode.argtypes = [ctypes.c_uint8, ctypes.c_uint16, _I64P, ctypes.c_size_t, _U8P, ctypes.c_size_t]
        lib.tilde_encode.restype = ctypes.c_int
        lib.tilde_decoder_new.argtypes = []
        lib.tilde_decoder_new.restype = ctypes.c_void_p
        lib.tilde_decoder_free.argtypes = [ctypes.c_void_p]
        lib.tilde_decoder_free.restype = None
        lib.tilde_decoder_feed.argtypes = [
            ctypes.c_void_p,
            ctypes.c_char_p,
            ctypes.c_size_t,
            _U8P,
            _U16P,
            _I32P,
            _I64P,
            ctypes.c_size_t,
        ]
        lib.tilde_decoder_feed.restype = ctypes.c_int
        lib.tilde_decoder_counters.argtypes = [ctypes.c_void_p, _U32P]
        lib.tilde_decoder_counters.restype = None
        self.lib = lib
        self.schema_hash: int = lib.tilde_schema_hash()
        self.max_values: int = lib.tilde_max_values()
        self._out = (ctypes.c_uint8 * _WIRE_CAP)()

    def encode_values(self, msg_id: int, seq: int, values: Sequence[int]) -> bytes:
        """Frames flat values with the firmware's encoder (reflect_pack + encode_frame)."""
        c_values = to_c_values(msg_id, values)
        arr = (ctypes.c_int64 * max(len(c_values), 1))(*c_values)
        n = self.lib.tilde_encode(msg_id, seq, arr, len(c_values), self._out, _WIRE_CAP)
        if n < 0:
            raise ValueError(f"tilde_encode refused id 0x{msg_id:02X} with {len(c_values)} values")
        return bytes(self._out[:n])

    def encode(self, message: Message, seq: int) -> bytes:
        """Frames a message with the firmware's encoder."""
        return self.encode_values(message.ID, seq, message.values())

    def decoder(self) -> NativeDecoder:
        return NativeDecoder(self)
