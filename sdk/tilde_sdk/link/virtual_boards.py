"""Running virtual boards announce themselves here, so discovery can list them.

Each running simulator (started through VirtualTeleHand / VirtualDeltaHand) has one
JSON file in the registry directory::

    $TILDE_REGISTRY_DIR            if set (tests point it at a temporary directory)
    $XDG_RUNTIME_DIR/tilde         if XDG_RUNTIME_DIR is set
    /tmp/tilde-<uid>               otherwise (created 0700)

named `<kind>-<pid>.json`, where pid is the simulator process's, holding::

    {"version": 1, "kind": "deltahand", "board_kind": "VIRTUAL_DELTAHAND",
     "pid": 12345, "start_ticks": 987654, "owner_pid": 12340, "created": 1700000000.0,
     "host": "/dev/pts/7", "ports": {"host": "/dev/pts/7", "twin": "/dev/pts/8",
     "control": "tcp:127.0.0.1:40124"}, "name": "deltahand_sim"}

`host` is the URL of the board's host link (what Device opens). An entry whose
process is gone (or is a zombie, or whose pid now belongs to another process: the
start time differs) is stale: `entries()` ignores and deletes it. Set
TILDE_REGISTRY=0 to stop simulators from registering.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ENV_DIR = "TILDE_REGISTRY_DIR"
ENV_ENABLE = "TILDE_REGISTRY"
VERSION = 1

# Harness program name -> (board kind, banner key of the host link, BoardKind name).
SIMULATORS: dict[str, tuple[str, str, str]] = {
    "deltahand_sim": ("deltahand", "HOST", "VIRTUAL_DELTAHAND"),
    "telehand_sim": ("telehand", "UART0", "VIRTUAL_TELEHAND"),
}


@dataclass(frozen=True)
class VirtualBoardEntry:
    """One registered virtual board."""

    kind: str  # "deltahand" or "telehand"
    pid: int
    host: str  # the host link's URL (a pty path or socket://127.0.0.1:PORT)
    ports: dict[str, str] = field(default_factory=dict)
    board_kind: str = ""
    owner_pid: int = 0
    created: float = 0.0
    name: str = ""
    path: Path | None = None  # the registry file

    @property
    def spec(self) -> str:
        """The spec that names exactly this board: virtual:<kind>:<pid>."""
        return f"virtual:{self.kind}:{self.pid}"


def registry_dir(create: bool = False) -> Path:
    """The registry directory (see the module doc)."""
    env = os.environ.get(ENV_DIR)
    if env:
        d = Path(env)
    elif os.environ.get("XDG_RUNTIME_DIR"):
        d = Path(os.environ["XDG_RUNTIME_DIR"]) / "tilde"
    else:
        d = Path(tempfile.gettempdir()) / f"tilde-{os.getuid()}"
    if create:
        d.mkdir(mode=0o700, parents=True, exist_ok=True)
    return d


def enabled() -> bool:
    return os.environ.get(ENV_ENABLE, "1").strip().lower() not in ("0", "no", "off", "false")


def _start_ticks(pid: int) -> int | None:
    """The process's start time in clock ticks since boot (/proc/<pid>/stat field 22),
    or None where /proc is not there. Raises ProcessLookupError for a zombie or no process."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        raise ProcessLookupError(pid) from None
    except OSError:
        return None
    rest = text[text.rfind(")") + 2 :].split()
    # rest[0] is field 3 (state); field 22 is rest[19].
    if rest and rest[0] in ("Z", "X"):
        raise ProcessLookupError(pid)
    try:
        return int(rest[19])
    except (IndexError, ValueError):
        return None


def pid_alive(pid: int, start_ticks: int | None = None) -> bool:
    """Whether `pid` runs (not a zombie) and, if `start_ticks` is given, is still the
    process that started then (pids are reused)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # another user's process: it exists
    if not Path("/proc").is_dir():
        return True
    try:
        ticks = _start_ticks(pid)
    except ProcessLookupError:
        return False
    return start_ticks is None or ticks is None or ticks == start_ticks


def register(
    kind: str,
    pid: int,
    host: str,
    ports: Mapping[str, str] | None = None,
    *,
    board_kind: str = "",
    name: str = "",
) -> Path:
    """Writes the entry of one running virtual board (atomically); returns its file."""
    d = registry_dir(create=True)
    try:
        ticks = _start_ticks(pid)
    except ProcessLookupError:
        ticks = None
    entry: dict[str, Any] = {
        "version": VERSION,
        "kind": kind,
        "board_kind": board_kind,
        "pid": pid,
        "start_ticks": ticks,
        "owner_pid": os.getpid(),
        "created": time.time(),
        "host": host,
        "ports": dict(ports or {}),
        "name": name,
    }
    path = d / f"{kind}-{pid}.json"
    fd, tmp = tempfile.mkstemp(prefix=f".{kind}-{pid}.", suffix=".tmp", dir=d)
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(entry, f, indent=1)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return path


def port_url(spec: str) -> str:
    """`/dev/pts/7` stays; `tcp:127.0.0.1:PORT` becomes a pyserial socket:// URL."""
    if spec.startswith("tcp:"):
        return "socket://" + spec[len("tcp:") :]
    return spec


def register_sim(name: str, pid: int, banner: Mapping[str, str]) -> Path | None:
    """Registers a harness from its program name and banner (SimProcess calls this).
    Returns None (and writes nothing) for an unknown harness, when disabled, or when the
    directory cannot be written: a simulator must start even then."""
    if not enabled() or name not in SIMULATORS:
        return None
    kind, host_key, board_kind = SIMULATORS[name]
    ports = {k.lower(): port_url(v) for k, v in banner.items() if k != "CONTROL"}
    ports["control"] = banner.get("CONTROL", "")
    host = port_url(banner[host_key])
    try:
        return register(kind, pid, host, ports, board_kind=board_kind, name=name)
    except OSError:
        return None


def unregister(path: Path | None) -> None:
    if path is not None:
        with contextlib.suppress(OSError):
            path.unlink()


def _load(path: Path) -> VirtualBoardEntry | None:
    try:
        raw = json.loads(path.read_text())
        entry = VirtualBoardEntry(
            kind=str(raw["kind"]),
            pid=int(raw["pid"]),
            host=str(raw["host"]),
            ports={str(k): str(v) for k, v in dict(raw.get("ports", {})).items()},
            board_kind=str(raw.get("board_kind", "")),
            owner_pid=int(raw.get("owner_pid", 0)),
            created=float(raw.get("created", 0.0)),
            name=str(raw.get("name", "")),
            path=path,
        )
    except (OSError, ValueError, KeyError, TypeError):
        return None
    ticks = raw.get("start_ticks")
    if not pid_alive(entry.pid, int(ticks) if isinstance(ticks, int) else None):
        return None
    return entry


def entries(kind: str | None = None, *, prune: bool = True) -> list[VirtualBoardEntry]:
    """The live virtual boards (of one kind, if given), oldest first. Stale or unreadable
    entries are skipped and, with `prune`, deleted."""
    d = registry_dir()
    if not d.is_dir():
        return []
    out: list[VirtualBoardEntry] = []
    for path in sorted(d.glob("*.json")):
        entry = _load(path)
        if entry is None:
            if prune:
                # Only delete what is clearly stale (not a file being written right now).
                with contextlib.suppress(OSError):
                    if time.time() - path.stat().st_mtime > 1.0 or _is_dead_file(path):
                        path.unlink()
            continue
        if kind is None or entry.kind == kind:
            out.append(entry)
    out.sort(key=lambda e: (e.created, e.pid))
    return out


def _is_dead_file(path: Path) -> bool:
    """A readable entry whose process is gone."""
    try:
        raw = json.loads(path.read_text())
        return not pid_alive(int(raw["pid"]))
    except (OSError, ValueError, KeyError, TypeError):
        return False


__all__ = [
    "ENV_DIR",
    "ENV_ENABLE",
    "SIMULATORS",
    "VirtualBoardEntry",
    "entries",
    "pid_alive",
    "register",
    "register_sim",
    "registry_dir",
    "unregister",
]
