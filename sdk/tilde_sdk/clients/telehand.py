"""The TeleHand client: the slider stream, calibration on the board, and twin forwarding.

Sliders are indexed in the TeleHand's own order (slider s on analog pin
SLIDER_PIN[s]); the board maps slider s to DeltaHand joint CAL_JOINT_MAP[s] and
reports both: `raw` in slider order, `joint_um` in joint order.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from ..link.device import Device
from ..protocol import messages as m
from .deltahand import WrongBoardError

N_SLIDERS = m.N_JOINTS
TELEHAND_KINDS = (m.BoardKind.TELEHAND, m.BoardKind.VIRTUAL_TELEHAND)
RAW_MAX = m.PARAMS[int(m.ParamId.CAL_RAW_MAX)].max


@dataclass(frozen=True)
class Calibration:
    """What the board stores per slider: raw counts at the 0 mm and 20 mm ends, inversion,
    and the DeltaHand joint the slider drives. `raw_min` < `raw_max` always; a slider that
    reads backwards has `invert` set instead."""

    raw_min: tuple[int, ...]
    raw_max: tuple[int, ...]
    invert: tuple[bool, ...]
    joint_map: tuple[int, ...]

    def __post_init__(self) -> None:
        for name in ("raw_min", "raw_max", "invert", "joint_map"):
            if len(getattr(self, name)) != N_SLIDERS:
                raise ValueError(f"Calibration.{name}: expected {N_SLIDERS} values, got {len(getattr(self, name))}")
        for s, (lo, hi) in enumerate(zip(self.raw_min, self.raw_max, strict=True)):
            if not 0 <= lo < hi <= RAW_MAX:
                raise ValueError(f"slider {s}: raw range {lo}..{hi} must satisfy 0 <= min < max <= {RAW_MAX}")
        if sorted(self.joint_map) != list(range(N_SLIDERS)):
            raise ValueError(f"joint_map must be a permutation of 0..{N_SLIDERS - 1}, got {list(self.joint_map)}")

    @classmethod
    def defaults(cls) -> Calibration:
        spec = m.PARAMS
        return cls(
            tuple(spec[int(m.ParamId.CAL_RAW_MIN)].default_for(s) for s in range(N_SLIDERS)),
            tuple(spec[int(m.ParamId.CAL_RAW_MAX)].default_for(s) for s in range(N_SLIDERS)),
            tuple(bool(spec[int(m.ParamId.CAL_INVERT)].default_for(s)) for s in range(N_SLIDERS)),
            tuple(spec[int(m.ParamId.CAL_JOINT_MAP)].default_for(s) for s in range(N_SLIDERS)),
        )

    def to_dict(self) -> dict[str, list[int]]:
        return {
            "raw_min": list(self.raw_min),
            "raw_max": list(self.raw_max),
            "invert": [int(v) for v in self.invert],
            "joint_map": list(self.joint_map),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Sequence[int]]) -> Calibration:
        return cls(tuple(d["raw_min"]), tuple(d["raw_max"]), tuple(bool(v) for v in d["invert"]), tuple(d["joint_map"]))


class TeleHand(Device):
    """The TeleHand on one port. `with TeleHand(port) as tele: print(tele.joints_mm())`."""

    def __init__(self, port: Any, **kwargs: Any) -> None:
        super().__init__(port, **kwargs)
        if self.info is not None and self.info.board_kind not in TELEHAND_KINDS:
            kind = m.BoardKind(self.info.board_kind).name
            self.close()
            raise WrongBoardError(f"{self.port_name} is a {kind}, not a TeleHand")

    # ---- the slider stream ---------------------------------------------------------
    def sliders(self, timeout: float = 1.0) -> m.Sliders:
        """The latest SLIDERS frame, waiting for the first one if none has arrived."""
        s = self.latest(m.Sliders)
        return s if s is not None else self.wait_for(m.Sliders, timeout=timeout)

    def joints_mm(self, timeout: float = 1.0) -> npt.NDArray[np.float64]:
        """Calibrated slider positions in DeltaHand joint order, mm."""
        return np.asarray(self.sliders(timeout).joint_um, dtype=np.float64) / 1000.0

    def raw(self, timeout: float = 1.0) -> tuple[int, ...]:
        """Filtered ADC counts in slider order."""
        return self.sliders(timeout).raw

    def slider_stream(self, timeout: float = 1.0) -> Iterator[m.Sliders]:
        return self.stream(m.Sliders, timeout=timeout)

    # ---- calibration ---------------------------------------------------------------
    def calibration(self) -> Calibration:
        def per_slider(name: str) -> tuple[int, ...]:
            return tuple(self.get_param(name, s) for s in range(N_SLIDERS))

        return Calibration(
            per_slider("CAL_RAW_MIN"),
            per_slider("CAL_RAW_MAX"),
            tuple(bool(v) for v in per_slider("CAL_INVERT")),
            per_slider("CAL_JOINT_MAP"),
        )

    def write_calibration(self, cal: Calibration, *, save: bool = True) -> None:
        """Writes `cal` to the board, and with `save` stores it in EEPROM (else it lasts
        until the next reset)."""
        for s in range(N_SLIDERS):
            self.set_param("CAL_RAW_MIN", cal.raw_min[s], s)
            self.set_param("CAL_RAW_MAX", cal.raw_max[s], s)
            self.set_param("CAL_INVERT", int(cal.invert[s]), s)
            self.set_param("CAL_JOINT_MAP", cal.joint_map[s], s)
        if save:
            self.store_config(m.ConfigAction.SAVE)

    # ---- twin ----------------------------------------------------------------------
    def set_twin(self, enabled: bool) -> None:
        """Starts or stops forwarding SET_TARGETS on the twin UART."""
        self.set_param("TWIN_ENABLE", int(enabled))

    def twin_enabled(self) -> bool:
        return bool(self.get_param("TWIN_ENABLE"))
