"""The shared golden vectors, checked byte for byte in Python (C++: firmware/test/test_golden.cpp)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from cobs import cobs

from tilde_sdk.protocol import SCHEMA_HASH, StreamDecoder, crc16, encode
from tilde_sdk.protocol.messages import MESSAGES, SetMode

GOLDEN: dict[str, Any] = json.loads((Path(__file__).resolve().parents[2] / "protocol" / "golden.json").read_text())
BY_NAME = {cls.NAME: cls for cls in MESSAGES.values()}


def test_golden_matches_this_schema() -> None:
    assert int(GOLDEN["schema_hash"], 16) == SCHEMA_HASH, "protocol/golden.json is stale: run `make golden` and review"


def test_crc_check_value() -> None:
    assert GOLDEN["crc_check"]["input"] == "123456789"
    assert crc16(b"123456789") == int(GOLDEN["crc_check"]["value"], 16) == 0x29B1


@pytest.mark.parametrize("vec", GOLDEN["cobs"], ids=lambda v: v["name"])
def test_cobs_vector(vec: dict[str, str]) -> None:
    decoded, encoded = bytes.fromhex(vec["decoded"]), bytes.fromhex(vec["encoded"])
    assert cobs.encode(decoded) == encoded
    assert cobs.decode(encoded) == decoded


def test_cobs_edge_cases_are_pinned() -> None:
    names = {v["name"]: v for v in GOLDEN["cobs"]}
    assert names["empty"]["encoded"] == "01"
    assert names["single_zero"]["encoded"] == "0101"
    assert names["trailing_zeros"]["encoded"] == "0211010101"
    run254 = bytes.fromhex(names["run_254"]["encoded"])
    assert len(run254) == 255 and run254[0] == 0xFF  # no trailing 0x01 after a full final block
    run255 = bytes.fromhex(names["run_255"]["encoded"])
    assert len(run255) == 257 and run255[0] == 0xFF and run255[255] == 0x02


@pytest.mark.parametrize("vec", GOLDEN["frames"], ids=lambda v: v["name"])
def test_frame_vector(vec: dict[str, Any]) -> None:
    cls = BY_NAME[vec["message"]]
    fields = {k: tuple(v) if isinstance(v, list) else v for k, v in vec["fields"].items()}
    wire = bytes.fromhex(vec["wire"])
    assert encode(cls(**fields), vec["seq"]) == wire
    dec = StreamDecoder()
    (packet,) = dec.feed(wire)
    assert packet.seq == vec["seq"]
    assert packet.message == cls(**fields)
    assert dec.counters.errors == 0


@pytest.mark.parametrize("vec", GOLDEN["rejects"], ids=lambda v: v["name"])
def test_reject_vector(vec: dict[str, str]) -> None:
    wire = bytes.fromhex(vec["wire"])
    dec = StreamDecoder()
    assert dec.feed(wire) == []
    assert dec.last_error is not None and dec.last_error.value == vec["error"]
    assert dec.counters.errors == 1
    assert getattr(dec.counters, vec["error"]) == 1
    # The next valid frame still arrives.
    good = SetMode(mode=1)
    assert [p.message for p in dec.feed(encode(good, 1))] == [good]


def test_every_message_has_a_golden_frame() -> None:
    assert {v["message"] for v in GOLDEN["frames"]} == set(BY_NAME)
