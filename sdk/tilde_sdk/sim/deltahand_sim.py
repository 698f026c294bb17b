"""Start and drive the virtual DeltaHand (firmware/sim/deltahand/deltahand_sim).

The harness runs the real DeltaHand firmware core (the app, the controller and the
I2C drivers) on register-level chip models and twelve actuator plants, and exposes
the USB host link and the Serial1 twin link as ptys or TCP sockets. This module
starts it, reads the port names it prints, and speaks its control protocol::

    with VirtualDeltaHand(mode="lockstep", storage="hand.cfg") as hand:
        with Device(hand.host) as dh:             # tilde_sdk.device, over the host pty
            ...
        hand.run_us(10_000)                       # lockstep: advance 10 ms
        print(hand.positions_um(), hand.stats().checker_violations)

The binary is $TILDE_DELTAHAND_SIM, else build/native/firmware/sim/deltahand/deltahand_sim
(`make native`). The port names in `host`/`twin` work with `serial.serial_for_url`
(a pty path also with `serial.Serial`). See firmware/sim/README.md for the protocol.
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

from .telehand_sim import REPO_ROOT, Mode, SimError, _find, _port_url

DEFAULT_BINARY = REPO_ROOT / "build" / "native" / "firmware" / "sim" / "deltahand" / "deltahand_sim"
ENV_BINARY = "TILDE_DELTAHAND_SIM"

JOINTS = 12
ADC_CHIPS = 3
MOTOR_BOARDS = 3
STROKE_UM = 20_000
TWIN_BAUD = 2_000_000

Link = Literal["host", "twin"]
_BANNER_KEYS = ("HOST", "TWIN", "CONTROL")


def find_binary() -> Path:
    """The deltahand_sim executable ($TILDE_DELTAHAND_SIM or the native build)."""
    return _find(ENV_BINARY, DEFAULT_BINARY, "deltahand_sim", "Build it with `make native`")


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
        fields = line.split()
        if not fields or fields[0] != "stats":
            raise SimError(f"unexpected stats reply: {line!r}")
        raw = dict(f.split("=", 1) for f in fields[1:] if "=" in f)
        try:
            return cls(
                sim_us=int(raw["sim_us"]),
                board_us=int(raw["board_us"]),
                control_steps=int(raw["control_steps"]),
                i2c_busy_us=int(raw["i2c_busy_us"]),
                i2c_transactions=int(raw["i2c_transactions"]),
                host_rx=int(raw["host_rx"]),
                host_tx=int(raw["host_tx"]),
                twin_rx=int(raw["twin_rx"]),
                twin_tx=int(raw["twin_tx"]),
                twin_rx_lost=int(raw["twin_rx_lost"]),
                checker_commands=int(raw["checker_commands"]),
                checker_violations=int(raw["checker_violations"]),
                checker_first=raw["checker_first"],
                resets=int(raw["resets"]),
                speed=float(raw["speed"]),
                mode=raw["mode"],
                app_mode=raw["app_mode"],
                fault_flags=int(raw["fault_flags"]),
                raw=raw,
            )
        except (KeyError, ValueError) as exc:
            raise SimError(f"malformed stats reply: {line!r}") from exc


def _values(reply: str, tag: str) -> list[int]:
    fields = reply.split()
    if not fields or fields[0] != tag or len(fields) != JOINTS + 1:
        raise SimError(f"unexpected {tag} reply: {reply!r}")
    return [int(v) for v in fields[1:]]


def _check_index(what: str, value: int, count: int) -> int:
    if not 0 <= value < count:
        raise ValueError(f"{what} {value} out of range 0..{count - 1}")
    return int(value)


class VirtualDeltaHand:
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
        self.command_timeout_s = command_timeout_s
        self.returncode: int | None = None
        self._own_log = log is None
        if log is None:
            fd, log_name = tempfile.mkstemp(prefix="deltahand_sim_", suffix=".log")
            os.close(fd)
            self.log_path = Path(log_name)
        else:
            self.log_path = Path(log)
        args = [str(self.binary), "--mode", mode, "--host", host, "--twin", twin, "--control", "tcp:0"]
        if storage is not None:
            args += ["--storage", str(storage)]
        if trace is not None:
            args += ["--trace", str(trace)]
        if seconds is not None:
            args += ["--seconds", repr(float(seconds))]
        if seed is not None:
            args += ["--seed", str(int(seed))]
        if load is not None:
            args += ["--load", repr(float(load))]
        if start_um is not None:
            args += ["--start-um", str(int(start_um))]
        args += list(extra_args)
        self._log_file: IO[bytes] = open(self.log_path, "wb")  # noqa: SIM115 (closed in close())
        self._proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=self._log_file)
        self._sock: socket.socket | None = None
        self._rfile: IO[bytes] | None = None
        try:
            ports = self._read_banner(startup_timeout_s)
            self.host = _port_url(ports["HOST"])
            self.twin = _port_url(ports["TWIN"])
            control = ports["CONTROL"]
            if not control.startswith("tcp:"):
                raise SimError(f"unexpected CONTROL line: {control!r}")
            addr, _, port = control[len("tcp:") :].rpartition(":")
            self.control_address = (addr, int(port))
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
                raise SimError(f"deltahand_sim did not print READY within {timeout_s:.0f} s\n{self._log_tail()}")
            ready, _, _ = select.select([out], [], [], left)
            if not ready:
                continue
            chunk = os.read(out.fileno(), 4096)
            if not chunk:
                self._proc.wait(timeout=5)
                raise SimError(
                    f"deltahand_sim exited with status {self._proc.returncode} before READY "
                    f"({' '.join(map(str, self._proc.args))}):\n{self._log_tail()}"  # type: ignore[arg-type]
                )
            pending += chunk
            while b"\n" in pending:
                raw, pending = pending.split(b"\n", 1)
                line = raw.decode(errors="replace").strip()
                if line == "READY":
                    missing = set(_BANNER_KEYS) - ports.keys()
                    if missing:
                        raise SimError(f"deltahand_sim banner lacks {sorted(missing)}")
                    return ports
                key, _, value = line.partition(" ")
                if key in _BANNER_KEYS:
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
        """Stop the harness; return its exit status."""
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

    def __enter__(self) -> VirtualDeltaHand:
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
                f"deltahand_sim closed the control connection on {line!r} "
                f"(exit status {self._proc.returncode}):\n{self._log_tail()}"
            )
        text = reply.decode(errors="replace").strip()
        if text.startswith("err"):
            raise SimError(f"{line!r}: {text}")
        return text

    def time(self) -> tuple[int, int]:
        """(simulated microseconds, the board's own clock in ns).

        In lockstep the first is exactly the sum of the runs; the board's clock may be
        ahead of it by what its last main-loop pass (an I2C transaction, a control step)
        or the boot overran.
        """
        fields = self.command("time").split()
        return int(fields[1]), int(fields[2])

    def time_us(self) -> int:
        return self.time()[0]

    def run_us(self, us: int, *, timeout_s: float | None = None) -> int:
        """Advance simulated time by us (lockstep; other modes just wait); return the new time."""
        limit = timeout_s if timeout_s is not None else self.command_timeout_s + us / 1e6 * 10.0
        return int(self.command(f"run {int(us)}", timeout_s=limit).split()[1])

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

    def reset(self) -> int:
        """Power-cycle the board (storage kept, actuators stay where they are); return the time."""
        return int(self.command("reset").split()[1])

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
