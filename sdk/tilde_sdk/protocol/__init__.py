"""The Tilde wire protocol: generated messages, framing and the streaming decoder."""

from . import messages
from .base import FieldSpec, FieldValueError, Message, ParamSpec
from .framing import (
    CRC16_CHECK,
    DecodeCounters,
    DecodeError,
    FrameError,
    Packet,
    StreamDecoder,
    crc16,
    encode,
    encode_payload,
)
from .handshake import ProtocolMismatchError, check_info, foreign_info
from .messages import MESSAGES, PROTOCOL_VERSION, SCHEMA_HASH

__all__ = [
    "CRC16_CHECK",
    "MESSAGES",
    "PROTOCOL_VERSION",
    "SCHEMA_HASH",
    "DecodeCounters",
    "DecodeError",
    "FieldSpec",
    "FieldValueError",
    "FrameError",
    "Message",
    "Packet",
    "ParamSpec",
    "ProtocolMismatchError",
    "StreamDecoder",
    "check_info",
    "crc16",
    "encode",
    "encode_payload",
    "foreign_info",
    "messages",
]
