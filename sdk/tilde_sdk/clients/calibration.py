"""The TeleHand calibration flow, library side (a terminal renders it).

    with CalibrationSession(tele) as cal:   # the person has parked every slider at its 0 mm end
        while not done:                     # ... and moves each slider end to end
            render(cal.update())            # live rows: slider, pin, joint, min, max, now, ok?
        cal.save()                          # the board's EEPROM and <dir>/<board uid>.json

Readings are the SLIDERS stream's filtered raw counts, slider order, taken from every
frame (a reader-thread callback), so a quick sweep's ends are not missed between two
renders. Twin forwarding is switched off for the sweep. A slider whose start reading
is at the high end of its sweep is inverted. The file is keyed by the board's uid
(GELLO keys its offsets by USB serial), so restore() can put a calibration back on a
board whose EEPROM was lost.
"""

from __future__ import annotations

import contextlib
import json
import os
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import TildeError
from ..link.subscriptions import Received
from ..protocol import messages as m
from .telehand import N_SLIDERS, Calibration, TeleHand

ENV_DIR = "TILDE_CALIBRATION_DIR"
DEFAULT_DIR = Path("~/.config/tilde/calibration")
# A quarter of the 10-bit range: a real slider across 5 V sweeps ~1000 counts, so less
# means it was not moved end to end, or its wiper or a rail is not connected.
MIN_SPAN_COUNTS = 256
# The start reading must lie in this share of the sweep at one end ("parked at 0 mm").
END_ZONE = 0.15


class CalibrationError(TildeError):
    """The sweep is not usable; the message names each slider and what is wrong."""

    def __init__(self, problems: Sequence[str]) -> None:
        super().__init__("calibration not usable:\n  " + "\n  ".join(problems))
        self.problems = tuple(problems)


@dataclass(frozen=True)
class SliderRow:
    """One slider's sweep so far, for a live table."""

    slider: int
    pin: int  # analog pin, A<pin>
    joint: int  # the DeltaHand joint it drives
    raw_start: int
    raw_min: int
    raw_max: int
    raw_now: int
    inverted: bool  # the start reading is at the high end
    range_ok: bool
    problem: str  # "" when usable

    @property
    def span(self) -> int:
        return self.raw_max - self.raw_min

    @property
    def pin_name(self) -> str:
        return f"A{self.pin}"


def default_dir() -> Path:
    return Path(os.environ.get(ENV_DIR, str(DEFAULT_DIR))).expanduser()


def uid_hex(info: m.Info) -> str:
    return bytes(info.board_uid).hex()


def calibration_path(uid: str, path_dir: str | os.PathLike[str] | None = None) -> Path:
    return (Path(path_dir) if path_dir is not None else default_dir()) / f"telehand-{uid}.json"


def load_saved(uid: str, path_dir: str | os.PathLike[str] | None = None) -> Calibration:
    """The calibration saved for board `uid` (FileNotFoundError names the file)."""
    doc = json.loads(calibration_path(uid, path_dir).read_text())
    return Calibration.from_dict(doc["calibration"])


def restore(tele: TeleHand, path_dir: str | os.PathLike[str] | None = None, *, save: bool = True) -> Calibration:
    """Writes this board's saved file back to it (after a lost or reflashed EEPROM)."""
    cal = load_saved(uid_hex(_info(tele)), path_dir)
    tele.write_calibration(cal, save=save)
    return cal


def _info(tele: TeleHand) -> m.Info:
    return tele.info if tele.info is not None else tele.hello()


class CalibrationSession:
    """Collects each slider's sweep and turns it into a Calibration."""

    def __init__(
        self,
        tele: TeleHand,
        *,
        joint_map: Sequence[int] | None = None,
        min_span_counts: int = MIN_SPAN_COUNTS,
        margin_frac: float = 0.01,
        min_margin_counts: int = 3,
    ) -> None:
        self.tele = tele
        self.info = _info(tele)
        # Sweeping every slider end to end must not drive a DeltaHand in TWIN mode.
        self.twin_was_enabled = tele.twin_enabled()
        if self.twin_was_enabled:
            tele.set_twin(False)
        self.min_span_counts = min_span_counts
        self.margin_frac = margin_frac
        self.min_margin_counts = min_margin_counts
        self.pins = tuple(tele.get_param("SLIDER_PIN", s) for s in range(N_SLIDERS))
        self._joint_map = tuple(tele.calibration().joint_map)
        if joint_map is not None:
            self.joint_map = tuple(joint_map)
        self._lock = threading.Lock()
        self._start: list[int] = []
        self._lo: list[int] = []
        self._hi: list[int] = []
        self._now: list[int] = []
        self._frames = 0
        self._unsubscribe = tele.subscribe(m.Sliders, self._on_sliders)
        self.start()

    # ---- collecting --------------------------------------------------------------
    def start(self, timeout: float = 1.0) -> None:
        """Takes the current readings as the parked (0 mm end) ones and restarts the sweep."""
        raw = list(self.tele.wait_for(m.Sliders, timeout=timeout).raw)
        with self._lock:
            self._start, self._lo, self._hi, self._now = raw[:], raw[:], raw[:], raw[:]
            self._frames = 0

    def _on_sliders(self, rec: Received) -> None:
        msg = rec.message
        assert isinstance(msg, m.Sliders)
        with self._lock:
            if not self._start:
                return
            for s, v in enumerate(msg.raw):
                if v < self._lo[s]:
                    self._lo[s] = v
                elif v > self._hi[s]:
                    self._hi[s] = v
            self._now = list(msg.raw)
            self._frames += 1

    @property
    def frames(self) -> int:
        return self._frames

    @property
    def joint_map(self) -> tuple[int, ...]:
        """Joint driven by each slider: the board's map unless overridden."""
        return self._joint_map

    @joint_map.setter
    def joint_map(self, value: Sequence[int]) -> None:
        jm = tuple(int(v) for v in value)
        if sorted(jm) != list(range(N_SLIDERS)):
            raise ValueError(f"joint_map must be a permutation of 0..{N_SLIDERS - 1}, got {list(jm)}")
        self._joint_map = jm

    def update(self, timeout: float = 1.0) -> list[SliderRow]:
        """Waits for the next SLIDERS frame, then returns the rows."""
        self.tele.wait_for(m.Sliders, timeout=timeout)
        return self.rows()

    def rows(self) -> list[SliderRow]:
        with self._lock:
            start, lo, hi, now = self._start[:], self._lo[:], self._hi[:], self._now[:]
        out = []
        for s in range(N_SLIDERS):
            problem = self._problem(s, start[s], lo[s], hi[s])
            out.append(
                SliderRow(
                    slider=s,
                    pin=self.pins[s],
                    joint=self._joint_map[s],
                    raw_start=start[s],
                    raw_min=lo[s],
                    raw_max=hi[s],
                    raw_now=now[s],
                    inverted=start[s] - lo[s] > hi[s] - start[s],
                    range_ok=not problem,
                    problem=problem,
                )
            )
        return out

    def _problem(self, s: int, start: int, lo: int, hi: int) -> str:
        where = f"slider {s} (pin A{self.pins[s]}, joint {self._joint_map[s]})"
        span = hi - lo
        if span < self.min_span_counts:
            return (
                f"{where}: range {lo}..{hi} is {span} counts, under {self.min_span_counts}: "
                "move it from end to end (or check its wiring)"
            )
        if min(start - lo, hi - start) > END_ZONE * span:
            return (
                f"{where}: started at {start}, mid-range of {lo}..{hi}: park every slider at its 0 mm end, "
                "then start again"
            )
        return ""

    # ---- result ------------------------------------------------------------------
    def margin(self, span: int) -> int:
        """Counts taken off each end, so the real ends read exactly 0 and 20 mm despite noise."""
        return max(self.min_margin_counts, round(self.margin_frac * span))

    def result(self) -> Calibration:
        """The calibration from the sweep; CalibrationError names every unusable slider."""
        rows = self.rows()
        bad = [r.problem for r in rows if r.problem]
        if bad:
            raise CalibrationError(bad)
        lo = tuple(r.raw_min + self.margin(r.span) for r in rows)
        hi = tuple(r.raw_max - self.margin(r.span) for r in rows)
        return Calibration(lo, hi, tuple(r.inverted for r in rows), self._joint_map)

    def save(self, path_dir: str | os.PathLike[str] | None = None) -> Path:
        """Writes the result to the board and its EEPROM, reads it back, and writes
        <path_dir>/telehand-<uid>.json (default $TILDE_CALIBRATION_DIR or ~/.config/tilde/calibration)."""
        cal = self.result()
        self.tele.write_calibration(cal, save=True)
        back = self.tele.calibration()
        if back != cal:
            raise CalibrationError([f"the board holds {back.to_dict()} after writing {cal.to_dict()}"])
        path = calibration_path(uid_hex(self.info), path_dir)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self._document(cal), indent=2) + "\n")
        tmp.replace(path)  # never a half-written file
        return path

    def _document(self, cal: Calibration) -> dict[str, Any]:
        rows = self.rows()
        i = self.info
        return {
            "board_uid": uid_hex(i),
            "board_kind": m.BoardKind(i.board_kind).name,
            "firmware": f"{i.fw_major}.{i.fw_minor}.{i.fw_patch}",
            "saved_unix_s": round(time.time(), 3),
            "calibration": cal.to_dict(),
            "pins": list(self.pins),
            "sweep": {
                "start": [r.raw_start for r in rows],
                "min": [r.raw_min for r in rows],
                "max": [r.raw_max for r in rows],
            },
        }

    def close(self) -> None:
        with contextlib.suppress(ValueError):
            self._unsubscribe()

    def __enter__(self) -> CalibrationSession:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
