"""The virtual TeleHand: the real TeleHand firmware in simavr, driven from Python."""

from .telehand_sim import (
    ADC_CHANNELS,
    SLIDER_PINS,
    SLIDER_TRAVEL_MM,
    Mode,
    SimError,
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
    "Mode",
    "SimError",
    "SimStats",
    "VirtualTeleHand",
    "find_binary",
    "find_elf",
    "slider_mm_to_mv",
]
