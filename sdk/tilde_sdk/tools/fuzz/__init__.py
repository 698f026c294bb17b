"""Hostile input against a live board, with exact accounting (`tilde fuzz`).

    from tilde_sdk.tools.fuzz import run_fuzz
    report = run_fuzz(device, seconds=10, seed=1)   # any Device: real or virtual board
    print(report.render())
    assert report.ok, report.failures

Hypothesis generates the input (seeded, so a seed repeats a run): mutated frames (bit
flips, truncation, extension, a bad CRC, bad COBS, wrong lengths for an id, unknown ids,
another protocol version, frames too short and too long), garbage, frames glued to
garbage, stray delimiters, and valid frames the board must refuse or clamp (SET_TARGETS
outside the target limits, CONFIG_SET outside the schema's limits, enum values the
schema does not define, messages only a board sends). They are interleaved with valid
commands: PING every `ping_every_s`, and on a DeltaHand (switched to POSITION unless
`position_mode=False`) valid SET_TARGETS every `targets_every_s` so the watchdog stays
quiet. The fuzz bytes are paced by the board's own clock (the stream's mcu_time_us):
`rate_bytes_s`, in writes of at most `burst_bytes` (the TeleHand's receive ring is 256
bytes), so the figures do not depend on how fast the host or a simulator runs.

What must hold (FuzzReport.failures says which did not):

* the stream (JOINT_STATE or SLIDERS) keeps its rate: frames per board second during
  the fuzz >= 90 % of the rate before it, with no more than 1 % lost by sequence number;
* every PING is answered; the board did not reset (no sequence restart);
* on a DeltaHand every JOINT_STATE in POSITION/TWIN has each target_um within that
  joint's TARGET_MIN_UM..TARGET_MAX_UM, read from the board before the fuzz;
* no CONFIG_SET outside the schema's limits was accepted;
* the board's STATS counters for the host port moved exactly as the protocol says they
  must. The model: every byte written to the port during the run (Device.tap_tx) is fed,
  in order, to the SDK's StreamDecoder, which mirrors the firmware's decoder check for
  check and counter for counter (sdk/tests/test_streams.py holds them to that); the
  counters between the two STATS_GET frames that bracket the fuzz (each sent once, never
  retried) are what the board's rx_bytes, rx_frames and err_* deltas must be, exactly.
  This attributes every class exactly, bit flips included: a flip that makes a zero
  splits a frame into two rejected segments, a truncated frame may be SHORT, COBS or
  CRC, and the model says which. Where the board lost received bytes (STATS rx_lost:
  a UART overrun on real hardware) exact attribution is impossible: each lost byte can
  change the outcome of at most two segments, so every counter must then lie within
  2 x rx_lost of the model and rx_bytes + rx_lost must equal the bytes sent;
* the generator agrees with itself: every item built to fail one way (bad_crc ->
  crc, bad_cobs -> cobs, wrong_length -> length, unknown_id -> unknown_id, bad_version
  -> version, short -> short, too_long -> too_long, the valid kinds -> one frame) is
  classified that way by the model.

Nothing else may write to the board during a run. The board's configuration is not
changed (no CONFIG_SET inside the limits, no CONFIG_STORE that saves, no FAULT_CLEAR,
no SET_MODE but invalid ones), except the DeltaHand's mode (POSITION during the run, put
back to IDLE after it when it was IDLE before).

The modules, in the order a run uses them: kinds (the item kinds and the outcome each
must have), strategies (the frame generators), generator (seeded items), ledger (which
items go out, and how each is counted), commands (PING, SET_TARGETS, the STATS
brackets), pacing (the byte rate), observe (the reader thread's view), model (the
board-decoder model that predicts the counters), report (FuzzReport), verdict (what must
hold) and run (run_fuzz, step by step). Importing the package does not import hypothesis.
"""

from .generator import generate
from .kinds import EXPECT, FuzzItem
from .model import COUNTERS as COUNTERS
from .model import classify
from .report import FuzzReport
from .run import run_fuzz
from .strategies import strategies
from .verdict import judge

_judge = judge  # its name when the suite was one module; the tests still import it

__all__ = ["EXPECT", "FuzzItem", "FuzzReport", "classify", "generate", "run_fuzz", "strategies"]
