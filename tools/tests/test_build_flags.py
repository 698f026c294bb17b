"""CMake and PlatformIO give our firmware sources the flags of firmware/build_flags.json.

CMake's side is read from the compile database of the AVR build (build/avr, made by
`make avr-images` before pytest runs); PlatformIO's side is tools/pio_build_flags.py,
run here against a stand-in of PlatformIO's SCons environment.
"""

from __future__ import annotations

import configparser
import json
import shlex
from pathlib import Path
from typing import Any

import pytest

from tools import pio_build_flags as pbf

ROOT = Path(__file__).resolve().parents[2]
AVR_DB = ROOT / "build" / "avr" / "compile_commands.json"


def doc() -> dict[str, Any]:
    return pbf.load(ROOT)


def cmake_flags(source: str, target: str = "telehand") -> list[str]:
    """The arguments of CMake's compile command for firmware/<source> in <target> (AVR build)."""
    if not AVR_DB.is_file():
        pytest.fail(f"{AVR_DB} is missing: run `make avr-images` first")
    for entry in json.loads(AVR_DB.read_text()):
        mine = f"CMakeFiles/{target}.dir/" in entry["command"]
        if mine and Path(entry["file"]).resolve() == (ROOT / "firmware" / source).resolve():
            return shlex.split(entry["command"])
    raise AssertionError(f"firmware/{source} of {target} is not in {AVR_DB}")


def in_order(needles: tuple[str, ...], hay: list[str]) -> bool:
    it = iter(hay)
    return all(any(n == h for h in it) for n in needles)


def test_the_telehand_image_gets_the_json_flags_in_cmake() -> None:
    want = pbf.flags_for(doc(), "telehand")
    for source in ("telehand_mega/main.cpp", "common/control/controller.cpp", "telehand_mega/uart.cpp"):
        got = cmake_flags(source)
        assert in_order(want.src, got), (source, want.src, got)
        extra = want.files.get(source, ())
        assert in_order(extra, got[got.index(want.src[-1]) :]), (source, extra)
    assert "-fno-lto" not in cmake_flags("telehand_mega/main.cpp")
    # Beyond the toolchain's code-generation flags, only the JSON sets warnings, -O and -f flags.
    toolchain = set(cache_flags("CMAKE_CXX_FLAGS") + cache_flags("CMAKE_CXX_FLAGS_MINSIZEREL"))
    for source in ("telehand_mega/main.cpp", "telehand_mega/uart.cpp"):
        own = {f for f in cmake_flags(source) if f.startswith(("-W", "-O", "-f")) and f not in toolchain}
        assert own <= set(want.src) | set(want.files.get(source, ())), (source, own)


def cache_flags(name: str) -> list[str]:
    for line in (AVR_DB.parent / "CMakeCache.txt").read_text().splitlines():
        if line.startswith(name + ":"):
            return shlex.split(line.split("=", 1)[1])
    raise AssertionError(f"{name} is not in the AVR build's CMakeCache.txt")


def test_platformio_ini_spells_no_flags_of_its_own() -> None:
    ini = configparser.ConfigParser(interpolation=None)
    ini.read(ROOT / "platformio.ini")
    for section in ini.sections():
        for key in ("build_src_flags", "build_unflags"):
            assert not ini.has_option(section, key), f"[{section}] {key}: put flags in firmware/build_flags.json"
        tokens = shlex.split(ini.get(section, "build_flags", fallback="").replace("${env.build_flags}", ""))
        assert all(t.startswith(("-I", "-D")) or t == "firmware/common" for t in tokens), (section, tokens)
        if section.startswith("env:"):
            scripts = ini.get("env", "extra_scripts").split()
            assert scripts == ["pre:tools/pio_build_flags.py", "post:tools/pio_build_flags.py"]


class FakeEnv:
    """The part of PlatformIO's SCons environment the script touches."""

    def __init__(self, pioenv: str, post: bool = False) -> None:
        self.vars: dict[str, Any] = {"PIOENV": pioenv, "CCFLAGS": ["-Os", "-flto"], "CPPPATH": []}
        if post:
            self.vars["PIOMAINPROG"] = object()
        self.middlewares: list[tuple[Any, str]] = []
        self.objects: list[dict[str, Any]] = []

    def subst(self, s: str) -> str:
        return str(ROOT) if s == "$PROJECT_DIR" else s

    def __getitem__(self, k: str) -> Any:
        return self.vars[k]

    def __contains__(self, k: str) -> bool:
        return k in self.vars

    def get(self, k: str, default: Any = None) -> Any:
        return self.vars.get(k, default)

    def Append(self, **kw: list[str]) -> None:
        for k, v in kw.items():
            self.vars.setdefault(k, []).extend(v)

    def AddBuildMiddleware(self, callback: Any, pattern: str) -> None:
        self.middlewares.append((callback, pattern))

    def Object(self, node: Any, **kw: Any) -> dict[str, Any]:
        self.objects.append(kw)
        return kw


class FakeNode:
    def __init__(self, path: Path) -> None:
        self.path = path

    def srcnode(self) -> FakeNode:
        return self

    def get_abspath(self) -> str:
        return str(self.path)


def test_the_platformio_script_sets_the_same_flags() -> None:
    want = pbf.flags_for(doc(), "telehand")
    pre = FakeEnv("telehand")
    pbf._apply(pre)
    assert pre["SRC_BUILD_FLAGS"] == [" ".join(want.src)]
    assert pre["BUILD_FLAGS"] == [want.std] and want.std not in pre["BUILD_UNFLAGS"]
    (callback, pattern), *_ = pre.middlewares
    assert pattern == str(ROOT.resolve() / "firmware" / "*")
    assert callback.__code__.co_argcount == 2  # else PlatformIO does not pass the env
    build = FakeEnv("telehand")
    build.vars["CPPPATH"] = ["firmware/common", "/opt/core/cores/arduino"]
    out = callback(build, FakeNode(ROOT / "firmware" / "telehand_mega" / "uart.cpp"))
    assert out["CCFLAGS"][-1] == "-fno-lto" and out["CPPPATH"] == build.vars["CPPPATH"]  # AVR: -I for the core
    out = callback(build, FakeNode(ROOT / "firmware" / "telehand_mega" / "main.cpp"))
    assert "-fno-lto" not in out["CCFLAGS"]
    post = FakeEnv("telehand", post=True)
    pbf._apply(post)
    assert post["LINKFLAGS"] == list(want.link) and "SRC_BUILD_FLAGS" not in post.vars


def test_the_samd_core_headers_are_system_headers_for_our_sources() -> None:
    pre = FakeEnv("deltahand")
    pbf._apply(pre)
    callback = pre.middlewares[0][0]
    build = FakeEnv("deltahand")
    build.vars["CPPPATH"] = ["firmware/common", "/opt/samd/cores/arduino"]
    out = callback(build, FakeNode(ROOT / "firmware" / "deltahand_feather" / "main.cpp"))
    assert out["CPPPATH"] == ["firmware/common"]
    assert out["CCFLAGS"][:2] == ["-isystem", "/opt/samd/cores/arduino"]


def test_the_native_env_gets_the_warnings_only() -> None:
    native = pbf.flags_for(doc(), "native")
    assert native.src == tuple(doc()["warnings"]) and native.link == () and native.files == {}
