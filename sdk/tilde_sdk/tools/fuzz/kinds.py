"""The item kinds: what one piece of hostile input is, and the outcome each kind must have."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class FuzzItem:
    """One self-contained piece of hostile input: starts after a delimiter, ends with one."""

    kind: str
    data: bytes


# Item kinds and the one outcome each must have by construction (None: it depends on the bytes).
EXPECT: dict[str, str | None] = {
    "bad_crc": "crc",
    "bad_cobs": "cobs",
    "wrong_length": "length",
    "unknown_id": "unknown_id",
    "bad_version": "version",
    "short": "short",
    "too_long": "too_long",
    "out_of_range_targets": "frame",
    "bad_config": "frame",
    "bad_enum": "frame",
    "foreign": "frame",
    "bit_flip": None,
    "truncated": None,
    "extended": None,
    "garbage": None,
    "glued": None,
    "delimiters": None,
}
