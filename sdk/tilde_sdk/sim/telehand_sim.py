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

import contextlib
import os
import select
import socket
import subprocess
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import IO, Any, Literal

REPO_ROOT = Path(__file__).resolve().parents[3]
DEFAULT_BINARY = REPO_ROOT / "build" / "native" / "firmware" / "sim" / "telehand_sim"
DEFAULT_ELF = REPO_ROOT / "build" / "avr" / "firmware" / "telehand_mega" / "telehand.elf"
ENV_BINARY = "TILDE_TELEHAND_SIM"
ENV_ELF = "TILDE_TELEHAND_ELF"

Mode = Literal["realtime", "fast", "lockstep"]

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


class SimError(RuntimeError):
    """The harness answered `err ...`, failed to start, or died."""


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
        fields = line.split()
        if not fields or fields[0] != "stats":
            raise SimError(f"unexpected stats reply: {line!r}")
        raw = dict(f.split("=", 1) for f in fields[1:] if "=" in f)
        try:
            return cls(
                uart0_tx=int(raw["uart0_tx"]),
                uart1_tx=int(raw["uart1_tx"]),
                uart0_rx=int(raw["uart0_rx"]),
                uart1_rx=int(raw["uart1_rx"]),
                drops=int(raw["drops"]),
                sim_us=int(raw["sim_us"]),
                speed=float(raw["speed"]),
                max_speed=float(raw["max_speed"]),
                raw=raw,
            )
        except (KeyError, ValueError) as exc:
            raise SimError(f"malformed stats reply: {line!r}") from exc


def _find(env_name: str, default: Path, what: str, build: str) -> Path:
    env = os.environ.get(env_name)
    path = Path(env) if env else default
    if not path.is_file():
        how = f"${env_name}" if env else "the default path"
        raise FileNotFoundError(f"{what} not found at {path} ({how}). {build} (or set {env_name}).")
    return path


def find_binary() -> Path:
    """The telehand_sim executable ($TILDE_TELEHAND_SIM or the native build)."""
    return _find(ENV_BINARY, DEFAULT_BINARY, "telehand_sim", "Build it with `make native`")


def find_elf() -> Path:
    """The TeleHand firmware ELF ($TILDE_TELEHAND_ELF or the AVR build)."""
    return _find(
        ENV_ELF,
        DEFAULT_ELF,
        "TeleHand ELF",
        "Build the AVR tree: `cmake -S . -B build/avr -G Ninja -DCMAKE_TOOLCHAIN_FILE=cmake/avr-gcc.cmake && "
        "ninja -C build/avr`",
    )


def _port_url(spec: str) -> str:
    """`/dev/pts/7` stays; `tcp:127.0.0.1:PORT` becomes a pyserial socket:// URL."""
    if spec.startswith("tcp:"):
        return "socket://" + spec[len("tcp:") :]
    return spec


class VirtualTeleHand:
    """A running telehand_sim process and its control connection.

    Starts the harness on construction; `close()` (or leaving the `with` block)
    saves the EEPROM file, if any, and stops it.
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
        self.command_timeout_s = command_timeout_s
        self.returncode: int | None = None
        self._own_log = log is None
        if log is None:
            fd, log_name = tempfile.mkstemp(prefix="telehand_sim_", suffix=".log")
            os.close(fd)
            self.log_path = Path(log_name)
        else:
            self.log_path = Path(log)
        args = [str(self.binary), "--elf", str(self.elf), "--mode", mode]
        args += ["--uart0", uart0, "--uart1", uart1, "--control", "tcp:0"]
        if eeprom is not None:
            args += ["--eeprom", str(eeprom)]
        if trace is not None:
            args += ["--trace", str(trace)]
        if seconds is not None:
            args += ["--seconds", repr(float(seconds))]
        args += list(extra_args)
        self._log_file: IO[bytes] = open(self.log_path, "wb")  # noqa: SIM115 (closed in close())
        self._proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=self._log_file)
        self._sock: socket.socket | None = None
        self._rfile: IO[bytes] | None = None
        try:
            ports = self._read_banner(startup_timeout_s)
            self.uart0 = _port_url(ports["UART0"])
            self.uart1 = _port_url(ports["UART1"])
            control = ports["CONTROL"]
            if not control.startswith("tcp:"):
                raise SimError(f"unexpected CONTROL line: {control!r}")
            host, _, port = control[len("tcp:") :].rpartition(":")
            self.control_address = (host, int(port))
            self._sock = socket.create_connection(self.control_address, timeout=startup_timeout_s)
            self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._rfile = self._sock.makefile("rb")
        except BaseException:
            self._kill()
            raise

    # -- process management -------------------------------------------------

    def _log_tail(self, limit: int = 4000) -> str:
        try:
            text = self.log_path.read_text(errors="replace")
        except OSError:
            return ""
        return text[-limit:]

    def _read_banner(self, timeout_s: float) -> dict[str, str]:
        assert self._proc.stdout is not None
        out = self._proc.stdout
        deadline = time.monotonic() + timeout_s
        ports: dict[str, str] = {}
        pending = b""
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise SimError(f"telehand_sim did not print READY within {timeout_s:.0f} s\n{self._log_tail()}")
            ready, _, _ = select.select([out], [], [], left)
            if not ready:
                continue
            chunk = os.read(out.fileno(), 4096)
            if not chunk:
                self._proc.wait(timeout=5)
                raise SimError(
                    f"telehand_sim exited with status {self._proc.returncode} before READY "
                    f"({' '.join(map(str, self._proc.args))}):\n{self._log_tail()}"  # type: ignore[arg-type]
                )
            pending += chunk
            while b"\n" in pending:
                raw, pending = pending.split(b"\n", 1)
                line = raw.decode(errors="replace").strip()
                if line == "READY":
                    missing = {"UART0", "UART1", "CONTROL"} - ports.keys()
                    if missing:
                        raise SimError(f"telehand_sim banner lacks {sorted(missing)}")
                    return ports
                key, _, value = line.partition(" ")
                if key in ("UART0", "UART1", "CONTROL"):
                    ports[key] = value.strip()

    def _kill(self) -> int:
        if self._proc.poll() is None:
            self._proc.terminate()
            try:
                self._proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        self.returncode = self._proc.returncode
        self._close_files()
        return self.returncode

    def _close_files(self) -> None:
        if self._rfile is not None:
            self._rfile.close()
            self._rfile = None
        if self._sock is not None:
            self._sock.close()
            self._sock = None
        if self._proc.stdout is not None:
            self._proc.stdout.close()
        self._log_file.close()

    @property
    def alive(self) -> bool:
        return self._proc.poll() is None

    def close(self, timeout_s: float = 10.0) -> int:
        """Stop the harness (it saves the EEPROM file); return its exit status."""
        if self.returncode is not None:
            return self.returncode
        if self._proc.poll() is None and self._sock is not None:
            with contextlib.suppress(OSError, SimError):
                self.command("quit", timeout_s=timeout_s)
            with contextlib.suppress(subprocess.TimeoutExpired):
                self._proc.wait(timeout=timeout_s)
        code = self._kill()
        if self._own_log and code == 0:
            with contextlib.suppress(OSError):
                self.log_path.unlink()
        return code

    def __enter__(self) -> VirtualTeleHand:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # -- control protocol ---------------------------------------------------

    def command(self, line: str, *, timeout_s: float | None = None) -> str:
        """Send one control line and return the reply line; `err ...` raises SimError."""
        if self._sock is None or self._rfile is None:
            raise SimError("the simulator is closed")
        self._sock.settimeout(timeout_s if timeout_s is not None else self.command_timeout_s)
        try:
            self._sock.sendall(line.encode() + b"\n")
            reply = self._rfile.readline()
        except TimeoutError as exc:
            raise SimError(f"no reply to {line!r} in time") from exc
        except OSError as exc:
            raise SimError(f"control connection failed on {line!r}: {exc}\n{self._log_tail()}") from exc
        if not reply:
            self._proc.poll()
            raise SimError(
                f"telehand_sim closed the control connection on {line!r} "
                f"(exit status {self._proc.returncode}):\n{self._log_tail()}"
            )
        text = reply.decode(errors="replace").strip()
        if text.startswith("err"):
            raise SimError(f"{line!r}: {text}")
        return text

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

    def time(self) -> tuple[int, int]:
        """(simulated microseconds, cycles) since start."""
        fields = self.command("time").split()
        return int(fields[1]), int(fields[2])

    def time_us(self) -> int:
        return self.time()[0]

    def run_us(self, us: int, *, timeout_s: float | None = None) -> int:
        """Advance simulated time by us (lockstep; other modes just wait); return the new time."""
        limit = timeout_s if timeout_s is not None else self.command_timeout_s + us / 1e6 * 10.0
        return int(self.command(f"run {int(us)}", timeout_s=limit).split()[1])

    def reset(self) -> int:
        """Reset the chip (EEPROM kept, like a power cycle); return the simulated time."""
        return int(self.command("reset").split()[1])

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
