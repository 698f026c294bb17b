"""The DeltaHand's geometry, defined once. Set your build's figures here (or in a JSON/YAML file).

Frames and conventions (all lengths in mm, angles in degrees):

- Hand frame: origin at the hand centre on the palm plane (the plane of the carriages at zero
  travel), z up, fingers hanging below it (fingertips at z < 0).
- Finger f sits at angle ``finger_angles_deg[f]`` on a circle of ``finger_radius_mm``; its local
  frame is the hand frame shifted to that centre (not rotated), so tower angles are hand-frame angles.
- Tower k of finger f sits at ``tower_angles_deg[f][k]`` on a circle of ``base_radius_mm`` around
  the finger centre, and is driven by joint ``3f + k`` (the firmware's actuator order).
- Travel t is 0..``stroke_mm``; more travel moves the carriage down (-z), away from the palm, as the
  reference IK has it (carriage at height -t). Equal travel on a finger's three towers lowers its tip
  by exactly that much; travel on one tower pushes the tip away from that tower (with the reference
  legs near vertical, about 3 mm sideways per mm at first, rising along the other legs' arcs later).

Defaults: the reference hand. The paper (Tilde) and the reference code (DeltaHands) disagree on
base radius (paper 20, code 15), leg length (40 vs 42) and finger circle (paper 40; code 15 + base
radius). We take the code's 15 / 42 / 30 because those are the figures its kinematics ran with,
and because they reproduce the paper's own workspace figure (110 x 110 x 30 mm): they give
106 x 109 x 30 mm (tests/test_kinematics.py measures it), while the paper's 20 / 40 / 40 give
103 x 106 x 23 mm: too little height. (The paper's 20 mm may be the finger body's radius rather than
the leg joints'.) Platform radius 6 and the tower and finger angles come from the code only; the
20 mm stroke from both.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

N_FINGERS = 4
TOWERS_PER_FINGER = 3

# Reference-code tower angles, the same for every finger.
REFERENCE_TOWERS_DEG = (-90.0, 30.0, 150.0)
# Smallest separation of two towers of one finger: closer, the finger's FK is near singular.
MIN_TOWER_SEPARATION_DEG = 10.0


def _default_towers() -> tuple[tuple[float, float, float], ...]:
    return (REFERENCE_TOWERS_DEG,) * N_FINGERS


@dataclass(frozen=True)
class HandGeometry:
    """The kinematic figures of one DeltaHand build. Invalid figures raise ValueError at construction."""

    base_radius_mm: float = 15.0  # carriage joint circle (code 15; paper 20, see above)
    platform_radius_mm: float = 6.0  # fingertip-platform joint circle (code)
    leg_length_mm: float = 42.0  # joint to joint (code 42, 40 in one script; paper 40)
    stroke_mm: float = 20.0  # actuator travel (paper and code)
    finger_radius_mm: float = 30.0  # hand centre to finger centre (code: 15 + base radius; paper 40)
    finger_angles_deg: tuple[float, ...] = (135.0, 45.0, -45.0, -135.0)  # fingers 0..3 (code)
    # Per finger, the angle of towers 0, 1, 2, i.e. of joints 3f, 3f+1, 3f+2 (code: -90, 30, 150).
    # A 3-sequence in __init__ / from_dict applies to every finger.
    tower_angles_deg: tuple[tuple[float, ...], ...] = field(default_factory=_default_towers)
    tip_offset_mm: float = 0.0  # fingertip point below the platform centre (0: the platform centre)

    def __post_init__(self) -> None:
        for name in ("base_radius_mm", "platform_radius_mm", "leg_length_mm", "stroke_mm", "finger_radius_mm"):
            _check_number(name, getattr(self, name), minimum=0.0, allow_zero=name in ("platform_radius_mm",))
        _check_number("tip_offset_mm", self.tip_offset_mm)
        fingers = _float_tuple("finger_angles_deg", self.finger_angles_deg, N_FINGERS)
        object.__setattr__(self, "finger_angles_deg", fingers)
        object.__setattr__(self, "tower_angles_deg", _towers(self.tower_angles_deg))

        reach = abs(self.base_radius_mm - self.platform_radius_mm)
        if reach == 0.0:
            raise ValueError(
                "base_radius_mm equals platform_radius_mm: the legs are parallel and the fingertip "
                "position is not determined by the three travels"
            )
        if self.leg_length_mm <= reach:
            raise ValueError(
                f"leg_length_mm {self.leg_length_mm:g} must exceed |base_radius_mm - platform_radius_mm| = "
                f"{reach:g}, or no fingertip position is reachable"
            )
        for f, towers in enumerate(self.tower_angles_deg):
            for a in range(TOWERS_PER_FINGER):
                for b in range(a + 1, TOWERS_PER_FINGER):
                    sep = abs((towers[a] - towers[b] + 180.0) % 360.0 - 180.0)
                    if sep < MIN_TOWER_SEPARATION_DEG:
                        raise ValueError(
                            f"tower_angles_deg[{f}]: towers {a} and {b} are {sep:g} deg apart "
                            f"(at least {MIN_TOWER_SEPARATION_DEG:g} needed, 120 is ideal)"
                        )

    @property
    def home_depth_mm(self) -> float:
        """Depth of the platform centre below the palm at zero travel: sqrt(L² - (r_b - r_p)²)."""
        return math.sqrt(self.leg_length_mm**2 - (self.base_radius_mm - self.platform_radius_mm) ** 2)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON/YAML types; from_dict(to_dict()) == self."""
        out: dict[str, Any] = {f.name: getattr(self, f.name) for f in fields(self)}
        out["finger_angles_deg"] = list(self.finger_angles_deg)
        out["tower_angles_deg"] = [list(t) for t in self.tower_angles_deg]
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> HandGeometry:
        """Missing keys take the defaults; unknown keys are an error (a typo must not pass silently)."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown hand geometry key(s) {unknown}; known: {sorted(known)}")
        return cls(**dict(data))

    @classmethod
    def from_file(cls, path: str | Path) -> HandGeometry:
        """A .json, .yaml or .yml file holding a mapping of the fields (any subset)."""
        p = Path(path)
        if p.suffix.lower() not in (".json", ".yaml", ".yml"):
            raise ValueError(f"{p}: unknown geometry file type {p.suffix!r} (use .json, .yaml or .yml)")
        text = p.read_text(encoding="utf-8")
        if p.suffix.lower() != ".json":
            try:
                import yaml
            except ImportError as exc:
                raise ImportError(f"{p}: reading YAML needs PyYAML (pip install pyyaml), or use JSON") from exc
            data = yaml.safe_load(text)
        else:
            data = json.loads(text)
        if not isinstance(data, Mapping):
            raise ValueError(f"{p}: expected a mapping of geometry fields, got {type(data).__name__}")
        try:
            return cls.from_dict(data)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{p}: {exc}") from exc

    def to_file(self, path: str | Path) -> None:
        """Writes JSON or YAML by the suffix; a template for a user's own build."""
        p = Path(path)
        if p.suffix.lower() in (".yaml", ".yml"):
            import yaml

            p.write_text(yaml.safe_dump(self.to_dict(), sort_keys=False), encoding="utf-8")
        else:
            p.write_text(json.dumps(self.to_dict(), indent=2) + "\n", encoding="utf-8")


def _check_number(name: str, value: object, minimum: float | None = None, allow_zero: bool = True) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if minimum is not None and (value < minimum or (value == minimum and not allow_zero)):
        raise ValueError(f"{name} must be {'>=' if allow_zero else '>'} {minimum:g}, got {value!r}")


def _float_tuple(name: str, values: object, n: int) -> tuple[float, ...]:
    if isinstance(values, (str, bytes)) or not isinstance(values, Sequence) or len(values) != n:
        raise ValueError(f"{name} must be {n} numbers, got {values!r}")
    for i, v in enumerate(values):
        _check_number(f"{name}[{i}]", v)
    return tuple(float(v) for v in values)


def _towers(values: object) -> tuple[tuple[float, ...], ...]:
    name = "tower_angles_deg"
    if isinstance(values, Sequence) and len(values) == TOWERS_PER_FINGER and not isinstance(values[0], Sequence):
        values = [values] * N_FINGERS  # one triple for all fingers
    if isinstance(values, (str, bytes)) or not isinstance(values, Sequence) or len(values) != N_FINGERS:
        raise ValueError(f"{name} must be 3 angles (all fingers) or {N_FINGERS} triples, got {values!r}")
    return tuple(_float_tuple(f"{name}[{f}]", v, TOWERS_PER_FINGER) for f, v in enumerate(values))
