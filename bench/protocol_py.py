"""Python encode and decode rates of JOINT_STATE frames on one core.

Prints `BENCH <name> <value> <unit>` lines. Run with `make bench B=protocol`.
"""

from __future__ import annotations

import argparse
import time

from tilde_sdk.protocol import StreamDecoder, encode
from tilde_sdk.protocol.messages import JointState, Mode


def _frames(n: int) -> list[JointState]:
    return [
        JointState(
            mcu_time_us=k * 1000,
            position_um=tuple(1000 + (k * 13 + i * 1500) % 18000 for i in range(12)),
            target_um=tuple(1007 + (k * 13 + i * 1500) % 18000 for i in range(12)),
            effort=tuple((k % 2000) - 1000 for _ in range(12)),
            mode=int(Mode.POSITION),
            fault_flags=0,
        )
        for k in range(n)
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--frames", type=int, default=50_000)
    ap.add_argument("--chunk", type=int, default=4096, help="bytes per read, as from a serial port")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    msgs = _frames(args.frames)

    best_enc = 0.0
    wire: list[bytes] = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        wire = [encode(m, k & 0xFFFF) for k, m in enumerate(msgs)]
        best_enc = max(best_enc, len(msgs) / (time.perf_counter() - t0))
    stream = b"".join(wire)
    chunks = [stream[i : i + args.chunk] for i in range(0, len(stream), args.chunk)]

    best_dec = 0.0
    for _ in range(args.repeats):
        dec = StreamDecoder()
        n = 0
        t0 = time.perf_counter()
        for c in chunks:
            n += len(dec.feed(c))
        best_dec = max(best_dec, n / (time.perf_counter() - t0))
        if n != len(msgs) or dec.counters.errors:
            raise SystemExit(f"decoded {n} of {len(msgs)} frames, {dec.counters.errors} errors")
    print(f"BENCH protocol.py_decode_fps {best_dec:.0f} frames/s")
    print(f"BENCH protocol.py_encode_fps {best_enc:.0f} frames/s")
    print(f"BENCH protocol.joint_state_wire_bytes {len(wire[0])} bytes")


if __name__ == "__main__":
    main()
