"""Writes protocol/golden.json: frames and COBS vectors both languages must match.

Run deliberately (`make golden`) after a schema change, then review the diff: the
file is the contract, so its bytes only change when the wire format does.
"""

from __future__ import annotations

import json
import random
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "sdk"))

from cobs import cobs  # noqa: E402

from tilde_sdk.protocol import messages as m  # noqa: E402
from tilde_sdk.protocol.base import Message  # noqa: E402
from tilde_sdk.protocol.framing import crc16, encode, encode_payload  # noqa: E402

# Plain COBS vectors; the first five are the well-known ones.
COBS_CASES: list[tuple[str, bytes]] = [
    ("single_zero", b"\x00"),
    ("two_zeros", b"\x00\x00"),
    ("zero_inside", bytes.fromhex("11220033")),
    ("no_zero", bytes.fromhex("11223344")),
    ("trailing_zeros", bytes.fromhex("11000000")),
    ("empty", b""),
    ("all_zeros_16", b"\x00" * 16),
    ("run_253", bytes(range(1, 254))),
    ("run_254", bytes((i % 255) + 1 for i in range(254))),
    ("run_255", bytes((i % 255) + 1 for i in range(255))),
    ("run_254_then_zero", bytes((i % 255) + 1 for i in range(254)) + b"\x00"),
    ("run_508", bytes((i % 255) + 1 for i in range(508))),
    ("max_frame", bytes((i * 7) % 256 for i in range(m.MAX_FRAME))),
]


# Fields added after the first vectors draw from their own generator, so the frames of
# the messages that kept their layout keep their bytes.
_ADDED = {(name, "request_seq") for name in ("INFO", "PONG", "CONFIG_VALUE", "STATS")}
_added_rng = random.Random(26)


def _values(cls: type[Message], rng: random.Random, mode: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for f in cls.FIELDS:
        lo, hi = f.range
        if mode == "min":
            vals = [lo] * f.count
        elif mode == "max":
            vals = [hi] * f.count
        elif mode == "zero":
            vals = [0] * f.count
        else:
            gen = _added_rng if (cls.NAME, f.name) in _ADDED else rng
            vals = [gen.randint(lo, hi) for _ in range(f.count)]
        out[f.name] = vals if f.count > 1 else vals[0]
    return out


def _frame(name: str, cls: type[Message], seq: int, fields: dict[str, Any]) -> dict[str, Any]:
    msg = cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in fields.items()})
    return {"name": name, "message": cls.NAME, "seq": seq, "fields": fields, "wire": encode(msg, seq).hex()}


def _raw_frame(body: bytes) -> bytes:
    """A frame with a valid CRC over an arbitrary body."""
    return bytes(cobs.encode(body + crc16(body).to_bytes(2, "little"))) + b"\x00"


def main() -> None:
    rng = random.Random(20261212)
    frames = []
    for cls in m.MESSAGES.values():
        frames.append(_frame(f"{cls.NAME.lower()}_random", cls, rng.randint(0, 0xFFFF), _values(cls, rng, "random")))
    js = m.JointState
    frames.append(_frame("joint_state_zero", js, 0, _values(js, rng, "zero")))
    frames.append(_frame("joint_state_min", js, 0xFFFF, _values(js, rng, "min")))
    frames.append(_frame("joint_state_max", js, 0x8000, _values(js, rng, "max")))
    frames.append(
        _frame(
            "joint_state_typical",
            js,
            42,
            {
                "mcu_time_us": 123456789,
                "position_um": [1000 + 1500 * i for i in range(12)],
                "target_um": [1010 + 1500 * i for i in range(12)],
                "effort": [(-1) ** i * 80 * i for i in range(12)],
                "mode": int(m.Mode.POSITION),
                "fault_flags": 0,
            },
        )
    )
    frames.append(_frame("ping_max_time", m.Ping, 1, _values(m.Ping, rng, "max")))

    ok_targets = encode(m.SetTargets(target_um=(5000,) * 12), 9)
    body_ok = bytes(cobs.decode(ok_targets[:-1]))
    bad_crc = bytearray(body_ok)
    bad_crc[5] ^= 0x01
    big_payload = bytes(range(1, m.MAX_PAYLOAD + 1))
    rejects = [
        {"name": "bad_crc", "wire": (cobs.encode(bytes(bad_crc)) + b"\x00").hex(), "error": "crc"},
        {"name": "short_one_byte", "wire": "0211" + "00", "error": "short"},
        {"name": "short_header_only", "wire": _raw_frame(b"\x01\x10")[:].hex(), "error": "short"},
        {"name": "cobs_truncated_block", "wire": "051122" + "00", "error": "cobs"},
        {"name": "wrong_version", "wire": _raw_frame(b"\x02" + body_ok[1:-2]).hex(), "error": "version"},
        {
            "name": "unknown_id",
            "wire": _raw_frame(bytes([m.PROTOCOL_VERSION, 0xEE, 0, 0]) + b"\x01\x02").hex(),
            "error": "unknown_id",
        },
        {"name": "wrong_length", "wire": encode_payload(m.SetMode.ID, 3, b"\x01\x02").hex(), "error": "length"},
        {
            "name": "max_size_wrong_length",
            "wire": encode_payload(m.SetTargets.ID, 4, big_payload).hex(),
            "error": "length",
        },
        {
            "name": "one_over_max",
            "wire": _raw_frame(bytes([m.PROTOCOL_VERSION, m.SetTargets.ID, 0, 0]) + big_payload + b"\x07").hex(),
            "error": "too_long",
        },
        {
            "name": "garbage_no_zero_600",
            "wire": (bytes((i % 250) + 3 for i in range(600)) + b"\x00").hex(),
            "error": "too_long",
        },
    ]
    doc = {
        "about": "Golden vectors of the Tilde protocol. C++ (firmware/test/test_golden.cpp) and Python "
        "(sdk/tests/test_golden.py) check every vector byte for byte. Regenerate with `make golden` only when the "
        "wire format changes, and review the diff.",
        "schema_hash": f"0x{m.SCHEMA_HASH:08X}",
        "crc_check": {"algorithm": "CRC-16/CCITT-FALSE", "input": "123456789", "value": f"0x{crc16(b'123456789'):04X}"},
        "cobs": [{"name": n, "decoded": d.hex(), "encoded": cobs.encode(d).hex()} for n, d in COBS_CASES],
        "frames": frames,
        "rejects": rejects,
    }
    path = ROOT / "protocol" / "golden.json"
    path.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    print(f"wrote {path.relative_to(ROOT)}: {len(doc['cobs'])} COBS, {len(frames)} frames, {len(rejects)} rejects")


if __name__ == "__main__":
    main()
