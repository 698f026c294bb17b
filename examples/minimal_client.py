"""A DeltaHand client written from docs/protocol.md alone: no tilde_sdk import, only pyserial.

    python examples/minimal_client.py PORT --schema-hash 0xB6AD32D4 --target-mm 12

HELLO -> INFO, POSITION mode (NACK BUSY retried), targets at 50 Hz, a JOINT_STATE as JSON (docs/client.md).
"""

from __future__ import annotations

import argparse
import binascii
import json
import struct
import sys
import time

import serial  # pyserial

VERSION = 1
HELLO, INFO, SET_TARGETS, JOINT_STATE, SET_MODE, ACK, NACK = 0x01, 0x02, 0x10, 0x11, 0x20, 0x30, 0x31
POSITION, BUSY = 1, 10


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, xorout 0 (binascii's XMODEM with init 0xFFFF)."""
    return binascii.crc_hqx(data, 0xFFFF)


def cobs_encode(data: bytes) -> bytes:
    out, block = bytearray(), bytearray()
    for b in data:
        if b == 0:
            out += bytes([len(block) + 1]) + block
            block.clear()
        else:
            block.append(b)
            if len(block) == 254:  # a full block: code 0xFF, no zero implied
                out += b"\xff" + block
                block.clear()
    return bytes(out + bytes([len(block) + 1]) + block)


def cobs_decode(data: bytes) -> bytes | None:
    out, i = bytearray(), 0
    while i < len(data):
        code = data[i]
        if code == 0 or i + code > len(data):
            return None
        out += data[i + 1 : i + code]
        i += code
        if code < 0xFF and i < len(data):
            out.append(0)
    return bytes(out)


def frame(msg_id: int, seq: int, payload: bytes) -> bytes:
    body = struct.pack("<BBH", VERSION, msg_id, seq) + payload
    return cobs_encode(body + struct.pack("<H", crc16(body))) + b"\x00"


class Client:
    def __init__(self, port: str) -> None:
        self.port = serial.serial_for_url(port, baudrate=1_000_000, timeout=0.01)
        self.buf = bytearray()
        self.seq = 0

    def send(self, msg_id: int, payload: bytes) -> int:
        self.seq = (self.seq + 1) & 0xFFFF
        self.port.write(frame(msg_id, self.seq, payload))
        return self.seq

    def frames(self) -> list[tuple[int, int, bytes]]:
        """(msg_id, seq, payload) of every whole, valid frame read so far; the rest are dropped."""
        self.buf += self.port.read(4096)
        out = []
        while b"\x00" in self.buf:
            raw, _, rest = bytes(self.buf).partition(b"\x00")
            self.buf = bytearray(rest)
            body = cobs_decode(raw) if raw else None
            if body is None or len(body) < 6 or crc16(body[:-2]) != struct.unpack("<H", body[-2:])[0]:
                continue
            if body[0] == VERSION:
                out.append((body[1], struct.unpack("<H", body[2:4])[0], body[4:-2]))
        return out

    def wait(self, want: set[int], head: bytes = b"", timeout: float = 1.0) -> tuple[int, bytes]:
        """(id, payload) of the next frame of an id in `want` whose payload begins with `head`."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for msg_id, _, p in self.frames():
                if msg_id in want and p.startswith(head):
                    return msg_id, p
        raise TimeoutError(f"none of {sorted(want)} within {timeout} s")

    def hello(self, schema_hash: int) -> dict[str, int]:
        seq = self.send(HELLO, struct.pack("<BI", VERSION, schema_hash))
        p = self.wait({INFO}, struct.pack("<H", seq))[1]  # a reply begins with its request's seq
        kind, major, minor, patch, version, board_hash = struct.unpack("<BBBBBI", p[2:11])
        return {"board_kind": kind, "fw": major * 10000 + minor * 100 + patch, "protocol": version,
                "schema_hash": board_hash}  # fmt: skip

    def position_mode(self, timeout: float = 2.0) -> None:
        deadline = time.monotonic() + timeout
        while True:
            seq = self.send(SET_MODE, bytes([POSITION]))
            msg_id, p = self.wait({ACK, NACK}, struct.pack("<BH", SET_MODE, seq))  # ACK/NACK: id and seq
            if msg_id == ACK:
                return
            if p[3] != BUSY or time.monotonic() > deadline:  # BUSY: no reading yet, try again
                raise RuntimeError(f"SET_MODE refused: error {p[3]}, detail {struct.unpack('<H', p[4:6])[0]}")
            time.sleep(0.01)

    def set_targets(self, um: list[int]) -> None:
        self.send(SET_TARGETS, struct.pack("<12h", *um))

    def joint_state(self) -> dict[str, object]:
        self.port.reset_input_buffer()  # the stream never stops: drop what piled up, take the next one
        self.buf.clear()
        p = self.wait({JOINT_STATE})[1]
        v = struct.unpack("<I12h12h12hBH", p)
        return {"mcu_time_us": v[0], "position_um": list(v[1:13]), "target_um": list(v[13:25]),
                "effort": list(v[25:37]), "mode": v[37], "fault_flags": v[38]}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("port")
    ap.add_argument("--schema-hash", type=lambda s: int(s, 0), required=True, help="from docs/protocol.md")
    ap.add_argument("--target-mm", type=float, default=12.0)
    ap.add_argument("--seconds", type=float, default=1.5)
    a = ap.parse_args(argv)
    c = Client(a.port)
    info = c.hello(a.schema_hash)
    if (info["protocol"], info["schema_hash"]) != (VERSION, a.schema_hash):
        sys.exit(f"board speaks {info}: another protocol")
    c.position_mode()
    end = time.monotonic() + a.seconds
    while time.monotonic() < end:  # the watchdog holds the hand unless targets keep coming
        c.set_targets([round(a.target_mm * 1000)] * 12)
        time.sleep(0.02)
    print(json.dumps({"info": info, "state": c.joint_state()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
