"""Twin mode: the DeltaHand following the TeleHand, directly (UART to UART) or relayed by
the host, with a safe engage, the policy-to-person handover and link diagnostics."""

from .direct import DirectTwin, check_link, measure_link
from .engage import (
    DEFAULT_ENGAGED_TOL_MM,
    DEFAULT_MAX_MISMATCH_MM,
    DEFAULT_MAX_STEP_MM,
    DEFAULT_TICK_HZ,
    Engaged,
    EngageProgress,
    EngageReport,
    Follower,
    TwinMode,
    engage,
)
from .errors import EngageRefused, EngageTimeout, HandoverTimeout, RelayError, TwinError, TwinLinkError
from .handover import Handover, HandoverUpdate
from .link_report import TwinLinkReport
from .mismatch import Mismatch, MismatchRow, read_mismatch
from .relay import Forwarded, Relay, RelayStats

__all__ = [
    "DEFAULT_ENGAGED_TOL_MM",
    "DEFAULT_MAX_MISMATCH_MM",
    "DEFAULT_MAX_STEP_MM",
    "DEFAULT_TICK_HZ",
    "DirectTwin",
    "EngageProgress",
    "EngageRefused",
    "EngageReport",
    "EngageTimeout",
    "Engaged",
    "Follower",
    "Forwarded",
    "Handover",
    "HandoverTimeout",
    "HandoverUpdate",
    "Mismatch",
    "MismatchRow",
    "Relay",
    "RelayError",
    "RelayStats",
    "TwinError",
    "TwinLinkError",
    "TwinLinkReport",
    "TwinMode",
    "check_link",
    "engage",
    "measure_link",
    "read_mismatch",
]
