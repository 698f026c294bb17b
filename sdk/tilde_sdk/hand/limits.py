"""The actuators' travel limits as the protocol defines them: the stroke a target may ever take
on the wire (the limit parameters' own bounds) and the board's target limits out of the box
(TARGET_MIN_UM / TARGET_MAX_UM defaults), which the firmware clips to, so planners that drive a
stock board stay inside them."""

from __future__ import annotations

from ..protocol import messages as m

STROKE_MM = m.PARAMS[int(m.ParamId.TARGET_MAX_UM)].max / 1000.0


def _default_um(pid: m.ParamId) -> tuple[int, ...]:
    d = m.PARAMS[int(pid)].default
    return d if isinstance(d, tuple) else (d,)


# (the tightest joint's, where the defaults are per joint)
DEFAULT_LIMITS_MM = (
    max(_default_um(m.ParamId.TARGET_MIN_UM)) / 1000.0,
    min(_default_um(m.ParamId.TARGET_MAX_UM)) / 1000.0,
)
