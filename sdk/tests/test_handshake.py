"""Schema hash and the handshake's refusal to talk across schemas."""

from __future__ import annotations

import struct

import pytest

from tilde_sdk.protocol import PROTOCOL_VERSION, SCHEMA_HASH, ProtocolMismatchError, check_info, foreign_info
from tilde_sdk.protocol.messages import BoardKind, Info


def _info(version: int = PROTOCOL_VERSION, schema: int = SCHEMA_HASH) -> Info:
    return Info(
        board_kind=BoardKind.DELTAHAND,
        fw_major=0,
        fw_minor=3,
        fw_patch=1,
        protocol_version=version,
        schema_hash=schema,
        board_uid=(7,) * 16,
        capabilities=1,
        status=0,
        n_joints=12,
    )


def test_matching_info_is_accepted() -> None:
    check_info(_info())


def test_hash_mismatch_names_both_versions_and_hashes() -> None:
    with pytest.raises(ProtocolMismatchError) as err:
        check_info(_info(schema=0x12345678))
    text = str(err.value)
    assert "0x12345678" in text
    assert f"0x{SCHEMA_HASH:08X}" in text
    assert f"v{PROTOCOL_VERSION}" in text
    assert "DELTAHAND" in text and "0.3.1" in text
    assert err.value.board_hash == 0x12345678 and err.value.sdk_hash == SCHEMA_HASH


def test_version_mismatch_is_refused() -> None:
    with pytest.raises(ProtocolMismatchError, match=r"protocol v9 .* protocol v1"):
        check_info(_info(version=9))


def test_an_info_of_another_length_still_gives_its_hash() -> None:
    now = _info(schema=0x12345678)
    longer = now.pack() + b"\x07" * 6  # a later schema with fields added at the end
    got = foreign_info(longer)
    assert got is not None and (got.board_kind, got.fw_minor, got.schema_hash) == (BoardKind.DELTAHAND, 3, 0x12345678)
    with pytest.raises(ProtocolMismatchError, match="0x12345678"):
        check_info(got)
    old = struct.pack("<BBBBBI16BIHB", BoardKind.TELEHAND, 0, 1, 0, 1, 0x6CE6CF0B, *range(16), 3, 4, 12)
    got = foreign_info(old)  # before request_seq: board_kind first, 32 bytes
    assert got == Info(0, BoardKind.TELEHAND, 0, 1, 0, 1, 0x6CE6CF0B, tuple(range(16)), 3, 4, 12)
    assert foreign_info(b"\x01\x02\x03") is None
