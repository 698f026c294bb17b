"""When a virtual board ran a simulated instant, on the host's clock.

With `--trace-wall` both simulators write a `wall` line per run slice to their trace: the
slice's simulated start and the host CLOCK_MONOTONIC (Python's time.monotonic) just before
and just after it ran (firmware/sim/README.md). An instant inside a slice executed between
those two host times, whatever the simulator's pacing or a stall of its process did, so
events on two boards (and the host's own) can be compared on one clock to within a slice
(tens of microseconds), with no PING and no clock model.

Line formats: TeleHand `<cycle> wall <ns0> <ns1>` (16 MHz cycles); DeltaHand
`<us> wall <sim_ns> <ns0> <ns1>` (its simulated ns).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..protocol.framing import Packet, StreamDecoder

I64 = npt.NDArray[np.int64]
F64 = npt.NDArray[np.float64]


@dataclass(frozen=True)
class WallMap:
    """Run slices of one simulator: `start[i]` (simulated, the board's unit) ran on the host
    from `wall0[i]` to `wall1[i]` (s); slice i covers [start[i], start[i + 1])."""

    start: I64
    wall0: F64
    wall1: F64

    def __len__(self) -> int:
        return len(self.start)

    def bounds(self, t: int) -> tuple[float, float] | None:
        """(earliest, latest) host time at which simulated instant `t` ran; None outside the
        traced slices (the last slice's end is unknown, so it is left out too)."""
        i = int(np.searchsorted(self.start, t, side="right")) - 1
        if i < 0 or i >= len(self.start) - 1:
            return None
        return float(self.wall0[i]), float(self.wall1[i])


def read_wall_map(path: str | os.PathLike[str]) -> WallMap:
    """The `wall` lines of a telehand_sim or deltahand_sim trace. Raises ValueError if it has none."""
    start: list[int] = []
    w0: list[int] = []
    w1: list[int] = []
    with open(path, encoding="ascii", errors="replace") as f:
        for line in f:
            p = line.split()
            if len(p) < 4 or p[1] != "wall":
                continue
            s, a, b = (p[2], p[3], p[4]) if len(p) == 5 else (p[0], p[2], p[3])
            start.append(int(s))
            w0.append(int(a))
            w1.append(int(b))
    if not start:
        raise ValueError(f"{path}: no `wall` lines (was the simulator started with --trace-wall?)")
    order = np.argsort(np.asarray(start, dtype=np.int64), kind="stable")
    return WallMap(
        np.asarray(start, dtype=np.int64)[order],
        np.asarray(w0, dtype=np.float64)[order] / 1e9,
        np.asarray(w1, dtype=np.float64)[order] / 1e9,
    )


def uart_frames(path: str | os.PathLike[str], event: str = "tx0") -> list[tuple[int, Packet]]:
    """Every valid frame a telehand_sim trace shows the firmware sending (`tx0`/`tx1` bytes),
    with the cycle at which it wrote the frame's last byte (the 0x00 delimiter) to the UART:
    from the end of that cycle's run slice the host can read the whole frame (the simulator
    hands a byte to the port when the firmware writes it, not after its 10 bit times).
    Decoded as the host decodes them, so garbage is skipped the same way."""
    cycles: list[int] = []
    data = bytearray()
    with open(path, encoding="ascii", errors="replace") as f:
        for line in f:
            p = line.split()
            if len(p) == 3 and p[1] == event:
                cycles.append(int(p[0]))
                data.append(int(p[2], 16))
    out: list[tuple[int, Packet]] = []
    dec = StreamDecoder()
    start = 0
    for end, byte in enumerate(data):
        if byte == 0:
            out.extend((cycles[end], pkt) for pkt in dec.feed(bytes(data[start : end + 1])))
            start = end + 1
    return out
