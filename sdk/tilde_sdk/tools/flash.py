"""Flashing firmware with PlatformIO: `pio run -e <env> -t upload --upload-port <port>`.

    plan = plan_flash(port="/dev/ttyACM0")     # the board on the port picks the env
    print(plan.shell())                         # what would run
    flash(plan)                                 # runs it; returns pio's exit status
    flash_keeping_config(plan, ask=yes_or_no)   # the same, with the configuration kept (below)

An upload erases what the Feather stores (bossac --erase), so flash_keeping_config()
first keeps a host copy of the board's configuration (tilde_sdk.link.config_copy), then
uploads, waits for the board, and when it comes back on defaults offers (`ask`) to
write the copy back.

The environments come from the project's platformio.ini (`telehand`: board
megaatmega2560; `deltahand`: board adafruit_feather_m0); an env may be named by its
board too. With no env, the board on the port is recognised by its USB VID:PID
(tilde_sdk.link.discovery; so a board without Tilde firmware, or a Feather in its
bootloader, is found too), else by its INFO; with no port, the one connected board of
the env's kind is used, or none (PlatformIO then looks for it). A port may be a
discovery spec (`serial:<SN>`, `deltahand`). PlatformIO is an optional extra:
`pip install 'tilde_sdk[flash]'`.
"""

from __future__ import annotations

import configparser
import os
import shlex
import shutil
import subprocess
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import TildeError
from ..paths import REPO_ROOT

if TYPE_CHECKING:
    from ..link.device import Device
    from ..link.discovery import BoardPort

PIO_NAMES = ("pio", "platformio")
INSTALL_HINT = (
    "Install it with `pip install 'tilde_sdk[flash]'` "
    "(or see https://docs.platformio.org/en/latest/core/installation/), or pass its path with --pio; "
    "`tilde flash --dry-run` prints the command without running it."
)

# The PlatformIO board of each kind of board (discovery's kinds).
BOARD_OF_KIND: dict[str, str] = {"deltahand": "adafruit_feather_m0", "telehand": "megaatmega2560"}


class FlashError(TildeError):
    """No env or port could be decided, or the project has no such env."""


class PioNotFoundError(FlashError, FileNotFoundError):
    """PlatformIO's `pio` is not installed (or not on PATH)."""

    def __init__(self, searched: Sequence[str]) -> None:
        super().__init__(f"PlatformIO's `pio` command was not found (looked for {', '.join(searched)}). {INSTALL_HINT}")


@dataclass(frozen=True)
class FlashEnv:
    """One `[env:NAME]` of platformio.ini that builds a board image."""

    name: str
    board: str
    platform: str


@dataclass(frozen=True)
class FlashPlan:
    command: tuple[str, ...]
    env: FlashEnv
    port: str | None
    project_dir: Path

    def shell(self) -> str:
        return shlex.join(self.command)


def project_dir(start: str | Path | None = None) -> Path:
    """The nearest folder at or above `start` (default: cwd) with platformio.ini, else the repository's."""
    here = Path(start or Path.cwd()).resolve()
    for d in (here, *here.parents):
        if (d / "platformio.ini").is_file():
            return d
    if (REPO_ROOT / "platformio.ini").is_file():
        return REPO_ROOT
    raise FlashError(f"no platformio.ini at or above {here}; pass the Tilde checkout with --project-dir")


def read_envs(project: str | Path) -> dict[str, FlashEnv]:
    """The envs of platformio.ini that name a board (the native test env has none)."""
    ini = Path(project) / "platformio.ini"
    cp = configparser.ConfigParser(interpolation=None)
    if not cp.read(ini):
        raise FlashError(f"cannot read {ini}")
    envs = {}
    for section in cp.sections():
        if section.startswith("env:") and cp.has_option(section, "board"):
            name = section[len("env:") :]
            envs[name] = FlashEnv(name, cp.get(section, "board"), cp.get(section, "platform", fallback=""))
    return envs


def resolve_env(envs: dict[str, FlashEnv], name_or_board: str) -> FlashEnv:
    """An env by its name or by its board."""
    if name_or_board in envs:
        return envs[name_or_board]
    for env in envs.values():
        if env.board == name_or_board:
            return env
    known = ", ".join(f"{e.name} ({e.board})" for e in envs.values())
    raise FlashError(f"no PlatformIO env or board {name_or_board!r} in platformio.ini; known: {known}")


def usb_boards() -> list[BoardPort]:
    """Connected USB ports whose id names a board (bootloader ports included)."""
    from ..link.discovery import find_boards

    return find_boards(include_virtual=False)


def kind_by_handshake(port: str) -> str | None:
    """The kind of board on `port` by its INFO, for ports whose USB id says nothing."""
    from ..link.device import Device
    from ..link.discovery import BOARD_KIND_NAMES

    try:
        with Device(port, retries=0) as dev:
            return BOARD_KIND_NAMES.get(dev.info.board_kind) if dev.info is not None else None
    except (TildeError, OSError):
        return None


def _env_for_kind(envs: dict[str, FlashEnv], kind: str) -> FlashEnv:
    return resolve_env(envs, BOARD_OF_KIND[kind])


def _kind_of(env: FlashEnv) -> str | None:
    return next((k for k, b in BOARD_OF_KIND.items() if b == env.board), None)


def find_pio(explicit: str | None = None) -> str:
    """The pio executable: `explicit`, else on PATH, else PlatformIO's own install."""
    if explicit is not None:
        path = shutil.which(explicit)
        if path is None:
            raise PioNotFoundError([explicit])
        return path
    for name in PIO_NAMES:
        path = shutil.which(name)
        if path is not None:
            return path
    penv = Path(os.path.expanduser("~/.platformio/penv/bin/pio"))
    if penv.is_file() and os.access(penv, os.X_OK):
        return str(penv)
    raise PioNotFoundError([*PIO_NAMES, str(penv)])


def plan_flash(
    env: str | None = None,
    port: str | None = None,
    *,
    project: str | Path | None = None,
    pio: str = "pio",
    boards: Sequence[BoardPort] | None = None,
) -> FlashPlan:
    """Decides the env and port and builds the command (`boards` defaults to `usb_boards()`)."""
    from ..link.discovery import is_spec, resolve_board

    proj = project_dir() if project is None else Path(project)
    envs = read_envs(proj)
    if port is not None and is_spec(port):
        port = resolve_board(port).device
    if boards is None:
        boards = usb_boards() if env is None or port is None else []
    here = [b for b in boards if b.kind and not b.virtual and (port is None or port in (b.device, b.url))]
    if env is None:
        kinds = {b.kind for b in here if b.kind and not b.clone}
        if not kinds and port is not None:
            found = kind_by_handshake(port)
            kinds = {found} if found else set()
        if len(kinds) != 1:
            where = f"on {port}" if port else "connected"
            seen = ", ".join(f"{b.url} ({b.board})" for b in here) or "none recognised"
            raise FlashError(f"cannot tell which board to flash: boards {where}: {seen}. Pass --env.")
        chosen = _env_for_kind(envs, kinds.pop())
    else:
        chosen = resolve_env(envs, env)
    if port is None:
        ports = [b.url for b in here if b.kind == _kind_of(chosen)]
        if len(ports) > 1:
            raise FlashError(f"several {chosen.board} boards connected ({', '.join(ports)}); pass --port")
        port = ports[0] if ports else None  # none: PlatformIO looks for the board itself
    cmd = [pio, "run", "-d", str(proj), "-e", chosen.name, "-t", "upload"]
    if port is not None:
        cmd += ["--upload-port", port]
    return FlashPlan(tuple(cmd), chosen, port, proj)


Runner = Callable[..., "subprocess.CompletedProcess[bytes]"]


def flash(plan: FlashPlan, *, pio: str | None = None, run: Runner = subprocess.run) -> int:
    """Runs the plan with the installed pio (PioNotFoundError if there is none); pio's exit status."""
    exe = find_pio(pio)
    return run([exe, *plan.command[1:]], check=False).returncode


@dataclass(frozen=True)
class FlashResult:
    returncode: int
    copy: Path | None  # the configuration copy kept before the upload
    restored: tuple[str, ...] | None  # what restoring changed; None when nothing was written back
    notes: tuple[str, ...]


def _open(port: str) -> Device:
    from ..link.device import Device

    return Device(port, retries=0, reconnect=False)


def flash_keeping_config(
    plan: FlashPlan,
    *,
    ask: Callable[[list[str]], bool],
    pio: str | None = None,
    run: Runner = subprocess.run,
    wait_s: float = 30.0,
    config_dir: str | Path | None = None,
    open_device: Callable[[str], Device] = _open,
) -> FlashResult:
    """flash(), with the board's configuration copied before and (if `ask` agrees) restored after."""
    from ..link import config_copy as cc

    notes: list[str] = []
    copy: Path | None = None
    if plan.port is not None:
        try:
            with open_device(plan.port) as dev:
                copy = cc.save_copy(dev, config_dir)
            notes.append(f"configuration kept in {copy}")
        except (TildeError, OSError) as e:
            notes.append(f"no Tilde firmware answered on {plan.port} ({e}): no configuration to keep")
    rc = flash(plan, pio=pio, run=run)
    if rc != 0 or plan.port is None:
        if plan.port is None:
            notes.append("no port known: connect with `tilde config restore` to put a configuration back")
        return FlashResult(rc, copy, None, tuple(notes))
    back = _wait_for(plan.port, open_device, wait_s)
    if back is None:
        notes.append(f"the board did not answer on {plan.port} within {wait_s:g} s after the upload")
        return FlashResult(rc, copy, None, tuple(notes))
    with back as dev:
        if not cc.needs_restore(dev):
            notes.append("the board kept its stored configuration")
            return FlashResult(rc, copy, None, tuple(notes))
        found = cc.find_copy(dev, config_dir)
        if found is None:
            notes.append("the board runs on defaults and no copy of its configuration exists")
            return FlashResult(rc, copy, None, tuple(notes))
        lines = cc.differences(found, cc.read_values(dev))
        if not lines or not ask(lines):
            notes.append(f"not restored; later: tilde config restore {plan.port}")
            return FlashResult(rc, copy, None, tuple(notes))
        restored = cc.restore_copy(dev, found)
        notes.append(f"restored {len(restored)} parameters from {found.path}")
        return FlashResult(rc, copy, tuple(restored), tuple(notes))


def _wait_for(port: str, open_device: Callable[[str], Device], wait_s: float) -> Device | None:
    """The board on `port` once it answers again (a Feather re-enumerates after an upload)."""
    import time

    deadline = time.monotonic() + wait_s
    while True:
        try:
            return open_device(port)
        except (TildeError, OSError):
            if time.monotonic() >= deadline:
                return None
            time.sleep(0.5)
