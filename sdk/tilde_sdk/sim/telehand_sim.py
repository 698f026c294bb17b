"""Start and drive the virtual TeleHand (firmware/sim/telehand_sim).

The harness runs the real TeleHand ELF in simavr and exposes UART0 (host link)
and UART1 (twin link) as ptys or TCP sockets. This module starts it, reads the
port names it prints, and speaks its line-based control protocol::

    with VirtualTeleHand(mode="lockstep") as hand:
        port = hand.open_serial(0, timeout=0.1)   # pyserial object on UART0
        hand.set_slider_mm(0, 10.0)               # slider 0 (pin A0) to mid travel
        hand.run_us(5000)                         # lockstep: advance 5 ms

The binary is $TILDE_TELEHAND_SIM, else build/native/firmware/sim/telehand_sim
(`make native`); the ELF is $TILDE_TELEHAND_ELF, else
build/avr/firmware/telehand_mega/telehand.elf (the AVR tree). The port names in
`uart0`/`uart1` work with `serial.serial_for_url` (a pty path also with
`serial.Serial`). See firmware/sim/README.md for the protocol.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..link.virtual_boards import port_url
from ..paths import REPO_ROOT
from .process import Mode, SimProcess, find_file, flag_args, parse_stats

DEFAULT_BINARY = REPO_ROOT / "build" / "native" / "firmware" / "sim" / "telehand_sim"
DEFAULT_ELF = REPO_ROOT / "build" / "avr" / "firmware" / "telehand_mega" / "telehand.elf"
ENV_BINARY = "TILDE_TELEHAND_SIM"
ENV_ELF = "TILDE_TELEHAND_ELF"

ADC_CHANNELS = 16
SUPPLY_MV = 5000
UART_BAUD = 1_000_000
# Slider index -> analog pin: sliders 0..5 on A0..A5, sliders 6..11 on A8..A13.
SLIDER_PINS: tuple[int, ...] = (0, 1, 2, 3, 4, 5, 8, 9, 10, 11, 12, 13)
SLIDER_TRAVEL_MM = 20.0


def slider_mm_to_mv(mm: float) -> int:
    """Slider position (mm of travel) to the wiper voltage the Mega sees, in mV.

    For now a linear pot across the 5 V supply: 0 mm -> 0 mV, 20 mm -> 5000 mV.
    Positions outside 0..20 mm are clamped to the ends of travel. This is the
    one place to change when the real slider calibration is known.
    """
    mm = min(max(mm, 0.0), SLIDER_TRAVEL_MM)
    return round(mm / SLIDER_TRAVEL_MM * SUPPLY_MV)


@dataclass(frozen=True)
class SimStats:
    """The `stats` reply. `raw` holds every key=value field as text."""

    uart0_tx: int
    uart1_tx: int
    uart0_rx: int
    uart1_rx: int
    drops: int
    sim_us: int
    speed: float
    max_speed: float
    raw: dict[str, str]

    @classmethod
    def parse(cls, line: str) -> SimStats:
        return parse_stats(cls, line)


def find_binary() -> Path:
    """The telehand_sim executable ($TILDE_TELEHAND_SIM or the native build)."""
    return find_file(ENV_BINARY, DEFAULT_BINARY, "telehand_sim", "Build it with `make native`")


def find_elf() -> Path:
    """The TeleHand firmware ELF ($TILDE_TELEHAND_ELF or the AVR build)."""
    return find_file(
        ENV_ELF,
        DEFAULT_ELF,
        "TeleHand ELF",
        "Build the AVR tree: `cmake -S . -B build/avr -G Ninja -DCMAKE_TOOLCHAIN_FILE=cmake/avr-gcc.cmake && "
        "ninja -C build/avr`",
    )


class VirtualTeleHand(SimProcess):
    """A running telehand_sim process and its control connection.

    Starts the harness on construction; `close()` (or leaving the `with` block)
    saves the EEPROM file, if any, and stops it. `time()` gives (simulated us, CPU
    cycles at 16 MHz) since start.
    """

    def __init__(
        self,
        elf: str | os.PathLike[str] | None = None,
        *,
        binary: str | os.PathLike[str] | None = None,
        mode: Mode = "realtime",
        uart0: str = "pty",
        uart1: str = "pty",
        eeprom: str | os.PathLike[str] | None = None,
        trace: str | os.PathLike[str] | None = None,
        seconds: float | None = None,
        extra_args: Sequence[str] = (),
        log: str | os.PathLike[str] | None = None,
        startup_timeout_s: float = 15.0,
        command_timeout_s: float = 30.0,
    ) -> None:
        self.binary = Path(binary) if binary is not None else find_binary()
        self.elf = Path(elf) if elf is not None else find_elf()
        self.mode: Mode = mode
        args = [str(self.binary), "--elf", str(self.elf), "--mode", mode]
        args += ["--uart0", uart0, "--uart1", uart1, "--control", "tcp:0"]
        args += flag_args(
            ("--eeprom", eeprom), ("--trace", trace), ("--seconds", None if seconds is None else float(seconds))
        )
        args += list(extra_args)
        super().__init__(
            "telehand_sim",
            args,
            ("UART0", "UART1", "CONTROL"),
            log=log,
            startup_timeout_s=startup_timeout_s,
            command_timeout_s=command_timeout_s,
        )
        self.uart0 = port_url(self.ports["UART0"])
        self.uart1 = port_url(self.ports["UART1"])

    # -- control protocol ---------------------------------------------------

    @staticmethod
    def _at(at_us: int | None) -> str:
        return "" if at_us is None else f" at {int(at_us)}"

    def set_mv(self, ch: int, mv: int, *, at_us: int | None = None) -> None:
        """Set analog input A<ch> (0..15) to mv millivolts, now or at simulated time at_us."""
        self.command(f"set {int(ch)} {int(mv)}{self._at(at_us)}")

    def set_all_mv(self, mv: Sequence[int], *, at_us: int | None = None) -> None:
        """Set all 16 analog inputs at once."""
        if len(mv) != ADC_CHANNELS:
            raise ValueError(f"need {ADC_CHANNELS} values, got {len(mv)}")
        self.command("setall " + " ".join(str(int(v)) for v in mv) + self._at(at_us))

    def get_mv(self, ch: int) -> int:
        """The voltage currently applied to A<ch>, in mV."""
        return int(self.command(f"get {int(ch)}").split()[1])

    def set_slider_mm(self, slider: int, mm: float, *, at_us: int | None = None) -> None:
        """Move slider 0..11 (pins A0..A5, A8..A13) to mm of travel (see slider_mm_to_mv)."""
        if not 0 <= slider < len(SLIDER_PINS):
            raise ValueError(f"slider {slider} out of range 0..{len(SLIDER_PINS) - 1}")
        self.set_mv(SLIDER_PINS[slider], slider_mm_to_mv(mm), at_us=at_us)

    def eeprom_read(self, addr: int, length: int) -> bytes:
        return bytes.fromhex(self.command(f"eeprom read {int(addr)} {int(length)}").split()[1])

    def eeprom_write(self, addr: int, data: bytes) -> None:
        self.command(f"eeprom write {int(addr)} {data.hex()}")

    def eeprom_erase(self) -> None:
        self.command("eeprom erase")

    def eeprom_save(self) -> None:
        """Write the EEPROM file now (needs `eeprom=`)."""
        self.command("eeprom save")

    def stats(self) -> SimStats:
        return SimStats.parse(self.command("stats"))

    # -- ports --------------------------------------------------------------

    def serial_url(self, uart: int) -> str:
        if uart not in (0, 1):
            raise ValueError("uart must be 0 or 1")
        return self.uart0 if uart == 0 else self.uart1

    def open_serial(self, uart: int = 0, **kwargs: Any) -> Any:
        """A pyserial port on UART0/1 (kwargs go to serial.serial_for_url; baud 1 Mbaud)."""
        import serial  # pyserial; imported here so the module loads without it

        kwargs.setdefault("baudrate", UART_BAUD)
        return serial.serial_for_url(self.serial_url(uart), **kwargs)
