"""The model of the board's decoder: the SDK's StreamDecoder, which mirrors the firmware's
check for check and counter for counter (sdk/tests/test_streams.py holds them to that), fed
what the host wrote. It says what each item is and what the board's counters must do."""

from __future__ import annotations

from ...protocol import Message, StreamDecoder
from ...protocol import messages as m

# The decoder's counters, and the STATS field that reports each.
COUNTERS = ("bytes", "frames", "short", "too_long", "cobs", "crc", "version", "unknown_id", "length")
STATS_FIELDS = {
    "bytes": "rx_bytes",
    "frames": "rx_frames",
    "short": "err_short",
    "too_long": "err_too_long",
    "cobs": "err_cobs",
    "crc": "err_crc",
    "version": "err_version",
    "unknown_id": "err_unknown_id",
    "length": "err_length",
}
# What one segment can come to: a frame, or the counter its rejection moves.
OUTCOMES = ("frame", "short", "too_long", "cobs", "crc", "version", "unknown_id", "length")


def classify(data: bytes) -> tuple[list[str], list[Message]]:
    """What a fresh decoder makes of `data`: the outcome of each non-empty segment
    ('frame' or a counter name) and the valid messages."""
    dec = StreamDecoder()
    outcomes: list[str] = []
    msgs: list[Message] = []
    if not data.endswith(b"\x00"):
        raise ValueError("a fuzz item ends with a delimiter")
    for chunk in data.split(b"\x00")[:-1]:
        if not chunk:
            continue
        before = dec.counters.as_dict()
        pk = dec.feed(chunk + b"\x00")
        after = dec.counters.as_dict()
        if pk:
            outcomes.append("frame")
            msgs += [p.message for p in pk]
        else:
            outcomes += [k for k in OUTCOMES[1:] if after[k] != before[k]]
    return outcomes, msgs


def model_deltas(writes: list[bytes], first: int, last: int) -> dict[str, int] | None:
    """How far the model's counters move from just after write `first` to just after write
    `last` (the two STATS_GET that bracket the fuzz), `writes` fed in order: what the
    board's STATS deltas must be. None when a bracket is not among the writes."""
    model = StreamDecoder()
    snaps: dict[int, dict[str, int]] = {}
    for k, w in enumerate(writes):
        model.feed(w)
        if k in (first, last):
            snaps[k] = model.counters.as_dict()
    if first not in snaps or last not in snaps:
        return None
    return {k: snaps[last][k] - snaps[first][k] for k in COUNTERS}


def board_deltas(s0: m.Stats, s1: m.Stats) -> dict[str, int]:
    """How far the board's STATS counters moved from `s0` to `s1`, by counter name."""
    return {k: getattr(s1, STATS_FIELDS[k]) - getattr(s0, STATS_FIELDS[k]) for k in COUNTERS}
