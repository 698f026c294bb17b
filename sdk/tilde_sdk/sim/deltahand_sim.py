"""Start and drive the virtual DeltaHand (firmware/sim/deltahand/deltahand_sim).

The harness runs the real DeltaHand firmware core (the app, the controller and the
I2C drivers) on register-level chip models and twelve actuator plants, and exposes
the USB host link and the Serial1 twin link as ptys or TCP sockets. This module
starts it, reads the port names it prints, and speaks its control protocol::

    with VirtualDeltaHand(mode="lockstep", storage="hand.cfg") as hand:
        with Device(hand.host) as dh:             # tilde_sdk.link.device, over the host pty
            ...
        hand.run_us(10_000)                       # lockstep: advance 10 ms
        print(hand.positions_um(), hand.stats().checker_violations)

The binary is $TILDE_DELTAHAND_SIM, else build/native/firmware/sim/deltahand/deltahand_sim
(`make native`). The port names in `host`/`twin` work with `serial.serial_for_url`
(a pty path also with `serial.Serial`). See firmware/sim/README.md for the protocol.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from ..link.virtual_boards import port_url
from ..paths import REPO_ROOT
from .process import Mode, SimError, SimProcess, find_file, flag_args, parse_stats

DEFAULT_BINARY = REPO_ROOT / "build" / "native" / "firmware" / "sim" / "deltahand" / "deltahand_sim"
ENV_BINARY = "TILDE_DELTAHAND_SIM"

JOINTS = 12
ADC_CHIPS = 3
MOTOR_BOARDS = 3
STROKE_UM = 20_000
TWIN_BAUD = 2_000_000

Link = Literal["host", "twin"]


def find_binary() -> Path:
    """The deltahand_sim executable ($TILDE_DELTAHAND_SIM or the native build)."""
    return find_file(ENV_BINARY, DEFAULT_BINARY, "deltahand_sim", "Build it with `make native`")


@dataclass(frozen=True)
class DeltaHandSimStats:
    """The `stats` reply. `raw` holds every key=value field as text."""

    sim_us: int
    board_us: int
    control_steps: int
    i2c_busy_us: int
    i2c_transactions: int
    host_rx: int
    host_tx: int
    twin_rx: int
    twin_tx: int
    twin_rx_lost: int
    checker_commands: int
    checker_violations: int
    checker_first: str  # "none" until the first violation
    resets: int
    speed: float
    mode: str
    app_mode: str
    fault_flags: int
    raw: dict[str, str]

    @classmethod
    def parse(cls, line: str) -> DeltaHandSimStats:
        return parse_stats(cls, line)


def _values(reply: str, tag: str) -> list[int]:
    fields = reply.split()
    if not fields or fields[0] != tag or len(fields) != JOINTS + 1:
        raise SimError(f"unexpected {tag} reply: {reply!r}")
    return [int(v) for v in fields[1:]]


def _check_index(what: str, value: int, count: int) -> int:
    if not 0 <= value < count:
        raise ValueError(f"{what} {value} out of range 0..{count - 1}")
    return int(value)


class VirtualDeltaHand(SimProcess):
    """A running deltahand_sim process and its control connection.

    Starts the harness on construction; `close()` (or leaving the `with` block) stops
    it. The storage file, if any, is written by the firmware itself (CONFIG_STORE SAVE)
    and survives `reset()` and restarts.
    """

    def __init__(
        self,
        *,
        binary: str | os.PathLike[str] | None = None,
        mode: Mode = "realtime",
        host: str = "pty",
        twin: str = "pty",
        storage: str | os.PathLike[str] | None = None,
        trace: str | os.PathLike[str] | None = None,
        seconds: float | None = None,
        seed: int | None = None,
        load: float | None = None,
        start_um: int | None = None,
        extra_args: Sequence[str] = (),
        log: str | os.PathLike[str] | None = None,
        startup_timeout_s: float = 15.0,
        command_timeout_s: float = 30.0,
    ) -> None:
        self.binary = Path(binary) if binary is not None else find_binary()
        self.mode: Mode = mode
        args = [str(self.binary), "--mode", mode, "--host", host, "--twin", twin, "--control", "tcp:0"]
        args += flag_args(
            ("--storage", storage),
            ("--trace", trace),
            ("--seconds", None if seconds is None else float(seconds)),
            ("--seed", None if seed is None else int(seed)),
            ("--load", None if load is None else float(load)),
            ("--start-um", None if start_um is None else int(start_um)),
        )
        args += list(extra_args)
        super().__init__(
            "deltahand_sim",
            args,
            ("HOST", "TWIN", "CONTROL"),
            log=log,
            startup_timeout_s=startup_timeout_s,
            command_timeout_s=command_timeout_s,
        )
        self.host = port_url(self.ports["HOST"])
        self.twin = port_url(self.ports["TWIN"])

    # -- control protocol ---------------------------------------------------

    def time(self) -> tuple[int, int]:
        """(simulated microseconds, the board's own clock in ns).

        In lockstep the first is exactly the sum of the runs; the board's clock may be
        ahead of it by what its last main-loop pass (an I2C transaction, a control step)
        or the boot overran.
        """
        return super().time()

    def positions_um(self) -> list[int]:
        """The 12 actuators' true output positions (the plants', not the firmware's reading), um."""
        return _values(self.command("pos"), "pos")

    def wipers_mv(self) -> list[int]:
        """The 12 potentiometer wipers as the ADS1015s see them, noise-free, mV (20 mm = 3333 mV)."""
        return _values(self.command("wiper"), "wiper")

    def drives(self) -> list[int]:
        """The 12 motor drives as the TB6612 models see them, permille (+ extends)."""
        return _values(self.command("drive"), "drive")

    def block(self, joint: int, um: float) -> None:
        """An obstacle at um on actuator `joint`: from the side it is on, it cannot pass it."""
        self.command(f"block {_check_index('joint', joint, JOINTS)} {float(um):.3f}")

    def unblock(self, joint: int) -> None:
        self.command(f"unblock {_check_index('joint', joint, JOINTS)}")

    def load(self, joint: int, per_s: float, rest_um: float | None = None) -> None:
        """Spring load on `joint`: the motor runs per_s (mm/s) slower per mm past rest_um."""
        rest = "" if rest_um is None else f" {float(rest_um):.3f}"
        self.command(f"load {_check_index('joint', joint, JOINTS)} {float(per_s)!r}{rest}")

    def place(self, joint: int, um: float) -> None:
        """Move actuator `joint` to um at once (test setup)."""
        self.command(f"place {_check_index('joint', joint, JOINTS)} {float(um):.3f}")

    def pot_open(self, joint: int, mv: float | None = None) -> None:
        """Open the wiper of `joint`'s pot: it reads a rail (default 5 V: full scale) or mv."""
        volts = "" if mv is None else f" {float(mv):.3f}"
        self.command(f"pot open {_check_index('joint', joint, JOINTS)}{volts}")

    def pot_ok(self, joint: int) -> None:
        self.command(f"pot ok {_check_index('joint', joint, JOINTS)}")

    def adc_absent(self, chip: int) -> None:
        """ADS1015 `chip` (0..2, addresses 0x48..0x4A) stops answering on the bus."""
        self.command(f"adc absent {_check_index('chip', chip, ADC_CHIPS)}")

    def adc_present(self, chip: int) -> None:
        self.command(f"adc present {_check_index('chip', chip, ADC_CHIPS)}")

    def motor_absent(self, board: int) -> None:
        """Motor FeatherWing `board` (0..2, addresses 0x60..0x62) stops answering on the bus."""
        self.command(f"motor absent {_check_index('board', board, MOTOR_BOARDS)}")

    def motor_present(self, board: int) -> None:
        self.command(f"motor present {_check_index('board', board, MOTOR_BOARDS)}")

    def motor_off(self, board: int) -> None:
        """Motor FeatherWing `board`'s supply off: it NACKs everything and its bridges are dead."""
        self.command(f"motor off {_check_index('board', board, MOTOR_BOARDS)}")

    def motor_on(self, board: int) -> None:
        """The supply back on: the wing's PCA9685 comes up in its power-on reset state."""
        self.command(f"motor on {_check_index('board', board, MOTOR_BOARDS)}")

    def reset(self) -> int:
        """Power-cycle the board (storage kept, actuators stay where they are); return the time."""
        return super().reset()

    def upload(self) -> int:
        """A firmware upload as PlatformIO runs bossac (--erase): the stored configuration is
        erased and the board resets; return the time."""
        return int(self.command("upload").split()[1])

    def stats(self) -> DeltaHandSimStats:
        return DeltaHandSimStats.parse(self.command("stats"))

    # -- ports --------------------------------------------------------------

    def serial_url(self, link: Link = "host") -> str:
        if link not in ("host", "twin"):
            raise ValueError("link must be 'host' or 'twin'")
        url = self.host if link == "host" else self.twin
        if url.startswith("dev:"):
            raise ValueError(f"the {link} link is another program's device ({url[4:]}), not a port to open")
        return url

    def open_serial(self, link: Link = "host", **kwargs: Any) -> Any:
        """A pyserial port on the host or twin link (kwargs go to serial.serial_for_url)."""
        import serial  # pyserial; imported here so the module loads without it

        kwargs.setdefault("baudrate", TWIN_BAUD if link == "twin" else 1_000_000)
        return serial.serial_for_url(self.serial_url(link), **kwargs)
