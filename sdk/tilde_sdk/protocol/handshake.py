"""The HELLO/INFO handshake check: refuse, loudly, to talk across schemas."""

from __future__ import annotations

import struct

from .messages import PROTOCOL_VERSION, SCHEMA_HASH, BoardKind, Info

# INFO before request_seq (schema 0x6CE6CF0B and older): board_kind first, 32 bytes.
_LEGACY_INFO = struct.Struct("<BBBBBI16BIHB")
# request_seq to schema_hash: the same in this and every later schema.
_INFO_HEAD = struct.Struct("<HBBBBBI")


class ProtocolMismatchError(ConnectionError):
    """The board speaks another protocol version or schema than this SDK."""

    def __init__(self, board: Info, sdk_version: int = PROTOCOL_VERSION, sdk_hash: int = SCHEMA_HASH) -> None:
        self.board_version = board.protocol_version
        self.board_hash = board.schema_hash
        self.sdk_version = sdk_version
        self.sdk_hash = sdk_hash
        try:
            kind = BoardKind(board.board_kind).name
        except ValueError:
            kind = f"board kind {board.board_kind}"
        fw = f"{board.fw_major}.{board.fw_minor}.{board.fw_patch}"
        super().__init__(
            f"protocol mismatch with {kind} (firmware {fw}): board speaks protocol v{self.board_version} "
            f"schema 0x{self.board_hash:08X}, this SDK speaks protocol v{sdk_version} schema 0x{sdk_hash:08X}. "
            "Flash firmware and install an SDK built from the same protocol/tilde.yaml."
        )


def check_info(info: Info, sdk_version: int = PROTOCOL_VERSION, sdk_hash: int = SCHEMA_HASH) -> None:
    """Raises ProtocolMismatchError unless the board's INFO matches this SDK."""
    if info.protocol_version != sdk_version or info.schema_hash != sdk_hash:
        raise ProtocolMismatchError(info, sdk_version, sdk_hash)


def foreign_info(payload: bytes) -> Info | None:
    """The INFO of a board built from another schema, whose payload has another length
    than this SDK's (the decoder rejects it): all of it from a build before request_seq,
    else request_seq to schema_hash, the rest zero. None if it is too short for either."""
    if len(payload) == _LEGACY_INFO.size:
        v = _LEGACY_INFO.unpack(payload)
        return Info(0, v[0], v[1], v[2], v[3], v[4], v[5], v[6:22], v[22], v[23], v[24])
    if len(payload) >= _INFO_HEAD.size:
        return Info(*_INFO_HEAD.unpack_from(payload))
    return None
