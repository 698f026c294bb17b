"""PlatformIO's side of firmware/build_flags.json: our sources get the flags CMake gives them.

platformio.ini runs this file twice, as `pre:` and `post:` extra_script. Before the
platform's build script it sets the flags of our sources (build_src_flags), the C++
dialect and per-file flags (a build middleware); after it, once the Arduino framework
has appended its `-Os` to the link, the board's link flags go last so they win. The
Arduino core keeps the platform's own flags, as in the CMake build. `flags_for()` is the
logic, importable without SCons (tools/tests/test_build_flags.py checks it against CMake).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

FLAGS_FILE = Path("firmware") / "build_flags.json"
# The dialects the Arduino cores ask for, replaced by ours.
CORE_STDS = ("-std=gnu++11", "-std=gnu++14", "-std=gnu++17", "-std=c++11", "-std=c++14", "-std=c++17")


@dataclass(frozen=True)
class EnvFlags:
    """What one PlatformIO env adds for the project's own sources."""

    std: str
    src: tuple[str, ...]  # warnings, chip and board flags, in CMake's order
    link: tuple[str, ...]
    files: dict[str, tuple[str, ...]] = field(default_factory=dict)  # firmware/-relative path -> extra flags
    core_headers_system: bool = False  # the cores' include folders as -isystem for our sources


def load(project_dir: str | Path) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads((Path(project_dir) / FLAGS_FILE).read_text())
    return doc


def flags_for(doc: dict[str, Any], env_name: str) -> EnvFlags:
    """The flags of env `env_name`: a board of the JSON, else (the native test env) warnings only."""
    std = "-std=" + str(doc["cxx_std"])
    warnings = tuple(str(f) for f in doc["warnings"])
    board = doc["boards"].get(env_name)
    if board is None:
        return EnvFlags(std, warnings, ())
    arch = doc["arch"][board["arch"]]
    src = warnings + tuple(arch["compile"]) + tuple(board["compile"])
    files = {path: tuple(spec["flags"]) for path, spec in board["files"].items()}
    return EnvFlags(std, src, tuple(board["link"]), files, bool(arch["core_headers_system"]))


def _apply(env: Any) -> None:  # pragma: no cover - runs inside PlatformIO's SCons
    flags = flags_for(load(env.subst("$PROJECT_DIR")), env["PIOENV"])
    if "PIOMAINPROG" in env:  # post: the framework's link flags are in; ours go last
        env.Append(LINKFLAGS=list(flags.link))
        return
    env.Append(BUILD_UNFLAGS=[s for s in CORE_STDS if s != flags.std], BUILD_FLAGS=[flags.std])
    env.Append(SRC_BUILD_FLAGS=[" ".join(flags.src)])
    project = Path(env.subst("$PROJECT_DIR")).resolve()
    # Middlewares see every source PlatformIO builds, the framework's included: ours are under firmware/.
    env.AddBuildMiddleware(_ours(project, flags), str(project / "firmware" / "*"))


def _ours(project: Path, flags: EnvFlags) -> Any:  # pragma: no cover
    # PlatformIO passes the building env only to callbacks of exactly two arguments.
    def build(build_env: Any, node: Any) -> Any:
        # Where the JSON says so, the cores' headers are system headers: our warnings judge our code.
        mine: list[Any] = []
        system: list[Any] = []
        for inc in build_env.get("CPPPATH", []):
            path = Path(build_env.subst(str(inc)))
            path = path if path.is_absolute() else project / path
            ours = path.resolve().is_relative_to(project) or not flags.core_headers_system
            (mine if ours else system).append(inc)
        extra: tuple[str, ...] = ()
        src = Path(node.srcnode().get_abspath()).resolve()
        for rel, more in flags.files.items():
            if src == project / "firmware" / rel:
                extra = more
        isystem = [f for inc in system for f in ("-isystem", build_env.subst(str(inc)))]
        return build_env.Object(node, CPPPATH=mine, CCFLAGS=[*isystem, *build_env["CCFLAGS"], *extra])

    return build


try:
    from SCons.Script import DefaultEnvironment
except ImportError:  # imported by a test, not run by PlatformIO
    pass
else:  # pragma: no cover
    _apply(DefaultEnvironment())
