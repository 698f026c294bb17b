"""Framing: header + payload + CRC-16/CCITT-FALSE, COBS-encoded, 0x00-terminated.

Mirrors firmware/common/protocol/frame.cpp: the same checks in the same order, and
the same counters, so both decoders classify any byte stream identically.
"""

from __future__ import annotations

import binascii
import enum
import struct
from dataclasses import dataclass, fields
from typing import NamedTuple

from cobs import cobs

from .base import Message
from .messages import CRC_SIZE, HEADER_SIZE, MAX_FRAME, MAX_PAYLOAD, MESSAGES, PROTOCOL_VERSION, Info

CRC16_INIT = 0xFFFF
CRC16_CHECK = 0x29B1  # crc16(b"123456789")
_HEADER = struct.Struct("<BBH")
_MIN_FRAME = HEADER_SIZE + CRC_SIZE


def crc16(data: bytes, crc: int = CRC16_INIT) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no xorout)."""
    return binascii.crc_hqx(data, crc)


class FrameError(ValueError):
    """A frame cannot be encoded."""


class DecodeError(enum.Enum):
    """Why a received frame was rejected (the counter it lands in)."""

    SHORT = "short"
    TOO_LONG = "too_long"
    COBS = "cobs"
    CRC = "crc"
    VERSION = "version"
    UNKNOWN_ID = "unknown_id"
    LENGTH = "length"


@dataclass
class DecodeCounters:
    """Per-decoder counts, named as in STATS (err_*) and in the C++ decoder."""

    bytes: int = 0
    frames: int = 0
    short: int = 0
    too_long: int = 0
    cobs: int = 0
    crc: int = 0
    version: int = 0
    unknown_id: int = 0
    length: int = 0

    @property
    def errors(self) -> int:
        return self.short + self.too_long + self.cobs + self.crc + self.version + self.unknown_id + self.length

    def as_dict(self) -> dict[str, int]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


class Packet(NamedTuple):
    """A decoded frame: its sequence number and message."""

    seq: int
    message: Message


def encode_payload(msg_id: int, seq: int, payload: bytes) -> bytes:
    """Frames a raw payload (no id check: tests use it to build bad frames)."""
    if len(payload) > MAX_PAYLOAD:
        raise FrameError(f"payload of {len(payload)} bytes exceeds the maximum of {MAX_PAYLOAD}")
    if not 0 <= seq <= 0xFFFF:
        raise FrameError(f"seq {seq} does not fit u16")
    if not 0 <= msg_id <= 0xFF:
        raise FrameError(f"message id {msg_id} does not fit u8")
    body = _HEADER.pack(PROTOCOL_VERSION, msg_id, seq) + payload
    return bytes(cobs.encode(body + crc16(body).to_bytes(2, "little"))) + b"\x00"


def encode(message: Message, seq: int) -> bytes:
    """Encodes one message as a complete wire frame, delimiter included."""
    return encode_payload(message.ID, seq, message.pack())


# A block of COBS without zeros decodes to at least len - 1 bytes while it is shorter
# than 255 bytes, so a segment overflows the decoder's buffer exactly when it is
# longer than MAX_FRAME + 1 bytes (the firmware decoder agrees, byte for byte).
assert MAX_FRAME + 1 < 254, "the overflow rule below needs frames shorter than one COBS block"
_MAX_SEGMENT = MAX_FRAME + 1


class StreamDecoder:
    """Splits a byte stream into validated packets.

    Bytes after the last delimiter are kept (bounded) for the next call. Garbage
    costs at most the frame it corrupts: decoding resumes at the next 0x00.
    `rejected_info`: the payload of the last INFO rejected for its length, a board of
    another schema (the handshake reads its hash from it: handshake.foreign_info).
    """

    def __init__(self) -> None:
        self.counters = DecodeCounters()
        self.last_error: DecodeError | None = None
        self.rejected_info: bytes | None = None
        self._pending = b""
        self._discarding = False

    def feed(self, data: bytes) -> list[Packet]:
        """Returns every valid packet completed by `data`, in order."""
        c = self.counters
        c.bytes += len(data)
        buf = self._pending + data if self._pending else data
        parts = buf.split(b"\x00")
        tail = parts.pop()
        out: list[Packet] = []
        append = out.append
        messages = MESSAGES
        version = PROTOCOL_VERSION
        for chunk in parts:
            if not chunk:
                if self._discarding:
                    self._reject(DecodeError.TOO_LONG)
                    self._discarding = False
                continue
            if self._discarding or len(chunk) > _MAX_SEGMENT:
                self._discarding = False
                self._reject(DecodeError.TOO_LONG)
                continue
            try:
                raw = cobs.decode(chunk)
            except cobs.DecodeError:
                self._reject(DecodeError.COBS)
                continue
            n = len(raw)
            if n < _MIN_FRAME:
                self._reject(DecodeError.SHORT)
                continue
            if binascii.crc_hqx(raw[:-2], CRC16_INIT) != raw[-2] | (raw[-1] << 8):
                self._reject(DecodeError.CRC)
                continue
            if raw[0] != version:
                self._reject(DecodeError.VERSION)
                continue
            cls = messages.get(raw[1])
            if cls is None:
                self._reject(DecodeError.UNKNOWN_ID)
                continue
            if n - _MIN_FRAME != cls.PAYLOAD_SIZE:
                if cls is Info:
                    self.rejected_info = raw[4:-2]
                self._reject(DecodeError.LENGTH)
                continue
            c.frames += 1
            append(Packet(raw[2] | (raw[3] << 8), cls.unpack(raw[4:-2])))
        # Keep a bounded tail: once it cannot be a valid frame, remember only that.
        if len(tail) > _MAX_SEGMENT:
            self._discarding = True
            tail = b""
        self._pending = tail
        return out

    def take_rejected_info(self) -> bytes | None:
        """`rejected_info`, cleared."""
        raw, self.rejected_info = self.rejected_info, None
        return raw

    def _reject(self, err: DecodeError) -> None:
        self.last_error = err
        setattr(self.counters, err.value, getattr(self.counters, err.value) + 1)
