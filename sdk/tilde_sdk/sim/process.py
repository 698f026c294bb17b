"""A simulator harness process and its control channel, shared by the virtual boards.

A harness prints one `<KEY> <value>` line per port and then `READY` on stdout, and
answers one text line per command line on a TCP control socket (`err ...` on errors).
See firmware/sim/README.md.
"""

from __future__ import annotations

import contextlib
import os
import select
import socket
import subprocess
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import fields
from pathlib import Path
from types import TracebackType
from typing import IO, Literal, Self, TypeVar

from ..link import virtual_boards

Mode = Literal["realtime", "fast", "lockstep"]


class SimError(RuntimeError):
    """The harness answered `err ...`, failed to start, or died."""


def find_file(env_name: str, default: Path, what: str, build: str) -> Path:
    """$env_name if set, else `default`; FileNotFoundError saying how to build it if missing."""
    env = os.environ.get(env_name)
    path = Path(env) if env else default
    if not path.is_file():
        how = f"${env_name}" if env else "the default path"
        raise FileNotFoundError(f"{what} not found at {path} ({how}). {build} (or set {env_name}).")
    return path


def stats_fields(line: str) -> dict[str, str]:
    """The key=value fields of a `stats ...` reply."""
    fields = line.split()
    if not fields or fields[0] != "stats":
        raise SimError(f"unexpected stats reply: {line!r}")
    return dict(f.split("=", 1) for f in fields[1:] if "=" in f)


S = TypeVar("S")
_CONVERT: dict[str, Callable[[str], object]] = {"int": int, "float": float, "str": str}


def parse_stats(cls: type[S], line: str) -> S:
    """A `stats ...` reply as the dataclass `cls`: each field converted by its annotation
    (int, float or str), plus `raw`, every key=value field as text."""
    raw = stats_fields(line)
    try:
        values = {f.name: _CONVERT[str(f.type)](raw[f.name]) for f in fields(cls) if f.name != "raw"}  # type: ignore[arg-type]
    except (KeyError, ValueError) as exc:
        raise SimError(f"malformed stats reply: {line!r}") from exc
    return cls(**{**values, "raw": raw})


def flag_args(*flags: tuple[str, object]) -> list[str]:
    """`FLAG VALUE` for each given value; floats as repr so nothing is rounded."""
    out: list[str] = []
    for flag, value in flags:
        if value is not None:
            out += [flag, repr(value) if isinstance(value, float) else str(value)]
    return out


class SimProcess:
    """Starts a harness with `args` (its `--control tcp:0` included), reads the banner's
    `keys` (CONTROL among them) into `ports`, and connects to the control socket."""

    def __init__(
        self,
        name: str,
        args: Sequence[str],
        keys: Sequence[str],
        *,
        log: str | os.PathLike[str] | None,
        startup_timeout_s: float,
        command_timeout_s: float,
    ) -> None:
        self.name = name
        self.command_timeout_s = command_timeout_s
        self.returncode: int | None = None
        self._own_log = log is None
        if log is None:
            fd, log_name = tempfile.mkstemp(prefix=f"{name}_", suffix=".log")
            os.close(fd)
            self.log_path = Path(log_name)
        else:
            self.log_path = Path(log)
        self._keys = tuple(keys)
        self._command_lock = threading.Lock()
        self._log_file: IO[bytes] = open(self.log_path, "wb")  # noqa: SIM115 (closed in close())
        self._proc = subprocess.Popen(
            list(args), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=self._log_file
        )
        self._sock: socket.socket | None = None
        self._rfile: IO[bytes] | None = None
        self._registration: Path | None = None
        try:
            self.ports = self._read_banner(startup_timeout_s)
            control = self.ports["CONTROL"]
            if not control.startswith("tcp:"):
                raise SimError(f"unexpected CONTROL line: {control!r}")
            addr, _, port = control[len("tcp:") :].rpartition(":")
            self.control_address = (addr, int(port))
            self._sock = socket.create_connection(self.control_address, timeout=startup_timeout_s)
            self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._rfile = self._sock.makefile("rb")
            # Announce the board so tilde_sdk.link.discovery lists it (link/virtual_boards.py).
            self._registration = virtual_boards.register_sim(name, self._proc.pid, self.ports)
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
                raise SimError(f"{self.name} did not print READY within {timeout_s:.0f} s\n{self._log_tail()}")
            ready, _, _ = select.select([out], [], [], left)
            if not ready:
                continue
            chunk = os.read(out.fileno(), 4096)
            if not chunk:
                self._proc.wait(timeout=5)
                raise SimError(
                    f"{self.name} exited with status {self._proc.returncode} before READY "
                    f"({' '.join(map(str, self._proc.args))}):\n{self._log_tail()}"  # type: ignore[arg-type]
                )
            pending += chunk
            while b"\n" in pending:
                raw, pending = pending.split(b"\n", 1)
                line = raw.decode(errors="replace").strip()
                if line == "READY":
                    missing = set(self._keys) - ports.keys()
                    if missing:
                        raise SimError(f"{self.name} banner lacks {sorted(missing)}")
                    return ports
                key, _, value = line.partition(" ")
                if key in self._keys:
                    ports[key] = value.strip()

    def _kill(self) -> int:
        virtual_boards.unregister(self._registration)
        self._registration = None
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
    def pid(self) -> int:
        """The harness process's id."""
        return self._proc.pid

    @property
    def alive(self) -> bool:
        return self._proc.poll() is None

    def close(self, timeout_s: float = 10.0) -> int:
        """Stop the harness (`quit`: it saves its files); return its exit status."""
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

    def __enter__(self) -> Self:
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
        # One command in flight at a time: the operator thread and a test share the socket.
        with self._command_lock:
            reply = self._exchange(line, timeout_s)
        if not reply:
            self._proc.poll()
            raise SimError(
                f"{self.name} closed the control connection on {line!r} "
                f"(exit status {self._proc.returncode}):\n{self._log_tail()}"
            )
        text = reply.decode(errors="replace").strip()
        if text.startswith("err"):
            raise SimError(f"{line!r}: {text}")
        return text

    def _exchange(self, line: str, timeout_s: float | None) -> bytes:
        assert self._sock is not None and self._rfile is not None
        self._sock.settimeout(timeout_s if timeout_s is not None else self.command_timeout_s)
        try:
            self._sock.sendall(line.encode() + b"\n")
            return self._rfile.readline()
        except TimeoutError as exc:
            raise SimError(f"no reply to {line!r} in time") from exc
        except OSError as exc:
            raise SimError(f"control connection failed on {line!r}: {exc}\n{self._log_tail()}") from exc

    def time(self) -> tuple[int, int]:
        """(simulated microseconds since start, the harness's second clock field)."""
        fields = self.command("time").split()
        return int(fields[1]), int(fields[2])

    def time_us(self) -> int:
        return self.time()[0]

    def run_us(self, us: int, *, timeout_s: float | None = None) -> int:
        """Advance simulated time by us (lockstep; other modes just wait); return the new time."""
        limit = timeout_s if timeout_s is not None else self.command_timeout_s + us / 1e6 * 10.0
        return int(self.command(f"run {int(us)}", timeout_s=limit).split()[1])

    def reset(self) -> int:
        """Power-cycle the board (non-volatile storage kept); return the simulated time."""
        return int(self.command("reset").split()[1])
