"""The HELLO/INFO handshake check: refuse, loudly, to talk across schemas."""

from __future__ import annotations

from .messages import PROTOCOL_VERSION, SCHEMA_HASH, BoardKind, Info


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
