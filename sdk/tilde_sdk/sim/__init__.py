"""The virtual boards, driven from Python: the TeleHand (the real TeleHand firmware in
simavr) and the DeltaHand (the real DeltaHand firmware core on chip and actuator models)."""

from .deltahand_sim import DeltaHandSimStats, VirtualDeltaHand
from .deltahand_sim import find_binary as find_deltahand_binary
from .process import Mode, SimError
from .telehand_sim import (
    ADC_CHANNELS,
    SLIDER_PINS,
    SLIDER_TRAVEL_MM,
    SimStats,
    VirtualTeleHand,
    find_binary,
    find_elf,
    slider_mm_to_mv,
)

__all__ = [
    "ADC_CHANNELS",
    "SLIDER_PINS",
    "SLIDER_TRAVEL_MM",
    "DeltaHandSimStats",
    "Mode",
    "SimError",
    "SimStats",
    "VirtualDeltaHand",
    "VirtualTeleHand",
    "find_binary",
    "find_deltahand_binary",
    "find_elf",
    "slider_mm_to_mv",
]
