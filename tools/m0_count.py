#!/usr/bin/env python3
"""Exact instruction counts of benchmark regions on an emulated Cortex-M0.

Builds build/m0's tilde_bench_m0.elf (firmware/test/targets/m0/bench_main.cpp),
runs it in `qemu-system-arm -M microbit` with a TCG plugin (tools/m0_insn_window.c,
compiled here with the host C compiler) and prints one line per region:

    BENCH <name> <count> instructions

What is counted (see firmware/test/targets/m0/bench.hpp): every guest
instruction the region function and its callees execute, from its first
instruction up to but not including its final return; the markers, the call
into the region and the harness count nothing, so an empty region counts 0.
The harness's built-in regions check this on every run: "__empty" is the
calibration that is subtracted, and "__known_loop_201" (a hand-written loop of
1 + 100 x 2 instructions) must come out at exactly 201.

    python3 tools/m0_count.py                  # build, run, print
    python3 tools/m0_count.py --cross-check    # also count from a single-step trace
    python3 tools/m0_count.py --raw --all      # raw window counts, internal regions too

Exit status: 0 on success; 1 when the image reports a failed result, a count is
missing, or a self-check fails.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any, NoReturn

ROOT = Path(__file__).resolve().parent.parent
PLUGIN_SRC = ROOT / "tools" / "m0_insn_window.c"
ELF_REL = Path("firmware/test/targets/m0/tilde_bench_m0.elf")
BEGIN_SYM = "tilde_bench_begin"
END_SYM = "tilde_bench_end"
CALIBRATION = "__empty"
KNOWN = {"__known_loop_201": 201}

QEMU_BASE = [
    "qemu-system-arm",
    "-M",
    "microbit",
    "-nographic",
    "-monitor",
    "none",
    "-serial",
    "none",
    "-semihosting-config",
    "enable=on,target=native",
]


def die(msg: str) -> NoReturn:
    print(f"m0_count: {msg}", file=sys.stderr)
    sys.exit(1)


def run(cmd: list[str], **kw: Any) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, check=False, **kw)


def build(build_dir: Path) -> None:
    if not (build_dir / "build.ninja").exists():
        r = run(
            [
                "cmake",
                "-S",
                str(ROOT),
                "-B",
                str(build_dir),
                "-G",
                "Ninja",
                f"-DCMAKE_TOOLCHAIN_FILE={ROOT / 'cmake' / 'arm-none-eabi.cmake'}",
            ],
            stdout=subprocess.DEVNULL,
        )
        if r.returncode != 0:
            die("cmake configure failed")
    r = run(["ninja", "-C", str(build_dir), "tilde_bench_m0"], stdout=subprocess.DEVNULL)
    if r.returncode != 0:
        die("building tilde_bench_m0 failed")


def plugin(build_dir: Path) -> Path:
    so = build_dir / "m0_insn_window.so"
    if not so.exists() or so.stat().st_mtime < PLUGIN_SRC.stat().st_mtime:
        cc = os.environ.get("HOST_CC") or shutil.which("cc") or shutil.which("gcc") or "cc"
        build_dir.mkdir(parents=True, exist_ok=True)
        r = run([cc, "-O2", "-Wall", "-Wextra", "-Werror", "-shared", "-fPIC", "-o", str(so), str(PLUGIN_SRC)])
        if r.returncode != 0:
            die(f"compiling {PLUGIN_SRC} failed")
    return so


def symbols(elf: Path) -> dict[str, int]:
    r = run(["arm-none-eabi-nm", str(elf)], capture_output=True, text=True)
    if r.returncode != 0:
        die(f"arm-none-eabi-nm {elf} failed")
    out: dict[str, int] = {}
    for line in r.stdout.splitlines():
        parts = line.split()
        if len(parts) == 3:
            out[parts[2]] = int(parts[0], 16)
    for s in (BEGIN_SYM, END_SYM):
        if s not in out:
            die(f"{elf} has no symbol {s}")
    return out


def parse_image_output(text: str) -> tuple[list[str], list[str], bool]:
    names, fails, ended = [], [], False
    for line in text.splitlines():
        if line.startswith("BENCH_REGION "):
            names.append(line.split(None, 1)[1].strip())
        elif line.startswith("BENCH_FAIL"):
            fails.append(line)
        elif line.startswith("BENCH_END"):
            ended = True
    return names, fails, ended


def count_with_plugin(elf: Path, so: Path, syms: dict[str, int], timeout: float) -> tuple[list[int], str]:
    with tempfile.TemporaryDirectory() as td:
        out = Path(td) / "windows.txt"
        arg = f"{so},begin={syms[BEGIN_SYM]:#x},end={syms[END_SYM]:#x},out={out}"
        try:
            r = run([*QEMU_BASE, "-kernel", str(elf), "-plugin", arg], capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            die(f"qemu timed out after {timeout:.0f} s")
        if r.returncode != 0:
            sys.stderr.write(r.stdout + r.stderr)
            die(f"bench image exited with status {r.returncode}")
        text = out.read_text() if out.exists() else ""
    if "ERROR" in text:
        die("plugin: " + text)
    windows = [int(m.group(1)) for m in re.finditer(r"^WINDOW (\d+)$", text, re.M)]
    # QEMU 7.2 writes the semihosting console to its stderr.
    return windows, r.stdout + r.stderr


def one_insn_per_tb_args() -> list[str]:
    """-singlestep until QEMU 8.0; QEMU 8.1 renamed it."""
    r = run(["qemu-system-arm", "--version"], capture_output=True, text=True)
    m = re.search(r"version (\d+)\.(\d+)", r.stdout)
    if m and (int(m.group(1)), int(m.group(2))) >= (8, 1):
        return ["-accel", "tcg,one-insn-per-tb=on"]
    return ["-singlestep"]


def count_with_trace(elf: Path, syms: dict[str, int], timeout: float) -> list[int]:
    """Independent method: one translation block per instruction, no chaining,
    one exec-log line per executed block, counted between the markers. Reads
    QEMU 7.2's exec-log format ("Trace N: host [cs_base/pc/flags/cflags] sym")."""
    with tempfile.TemporaryDirectory() as td:
        log = Path(td) / "exec.log"
        try:
            r = run(
                [*QEMU_BASE, "-kernel", str(elf), *one_insn_per_tb_args(), "-d", "exec,nochain", "-D", str(log)],
                capture_output=True,
                text=True,
                timeout=timeout,
            )
        except subprocess.TimeoutExpired:
            die(f"qemu (trace) timed out after {timeout:.0f} s")
        if r.returncode != 0:
            die(f"bench image (trace run) exited with status {r.returncode}")
        begin, end = syms[BEGIN_SYM] & ~1, syms[END_SYM] & ~1
        pat = re.compile(r"^Trace \d+: \S+ \[[0-9a-f]+/([0-9a-f]+)/")
        windows, start, i = [], None, 0
        with open(log) as f:
            for line in f:
                m = pat.match(line)
                if not m:
                    continue
                pc = int(m.group(1), 16)
                if pc == begin:
                    start = i
                elif pc == end and start is not None:
                    windows.append(i - start)
                    start = None
                i += 1
    return windows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--build-dir", type=Path, default=ROOT / "build" / "m0")
    ap.add_argument("--elf", type=Path, help="bench image (default: BUILD_DIR/" + str(ELF_REL) + ")")
    ap.add_argument("--no-build", action="store_true", help="do not configure/build first")
    ap.add_argument("--raw", action="store_true", help="also print raw window counts")
    ap.add_argument("--all", action="store_true", help="also print the internal __ regions")
    ap.add_argument(
        "--cross-check", action="store_true", help="recount with a -singlestep exec trace and require equality"
    )
    ap.add_argument("--timeout", type=float, default=120.0)
    a = ap.parse_args()

    build_dir = a.build_dir.resolve()
    elf = (a.elf or build_dir / ELF_REL).resolve()
    if not a.no_build and a.elf is None:
        build(build_dir)
    if not elf.exists():
        die(f"{elf} does not exist (build it, or drop --no-build)")
    so = plugin(build_dir)
    syms = symbols(elf)

    windows, stdout = count_with_plugin(elf, so, syms, a.timeout)
    names, fails, ended = parse_image_output(stdout)
    if not ended:
        die("image did not reach BENCH_END:\n" + stdout)
    if len(names) != len(windows):
        die(f"{len(names)} regions reported but {len(windows)} windows counted")
    if not names or names[0] != CALIBRATION:
        die(f"first region must be {CALIBRATION}")
    if len(set(names)) != len(names):
        die("region names must be unique")

    if a.cross_check:
        traced = count_with_trace(elf, syms, a.timeout)
        if traced != windows:
            die(f"plugin and trace disagree:\n  plugin {windows}\n  trace  {traced}")
        print(f"# cross-check: plugin and single-step trace agree on {len(windows)} windows")

    base = windows[0]
    ok = True
    for name, raw in zip(names, windows, strict=False):
        n = raw - base
        if name in KNOWN and n != KNOWN[name]:
            print(f"m0_count: self-check {name} counted {n}, expected {KNOWN[name]}", file=sys.stderr)
            ok = False
        if name.startswith("__") and not a.all:
            continue
        extra = f"  (raw {raw}, calibration {base})" if a.raw else ""
        print(f"BENCH {name} {n} instructions{extra}")
    for f in fails:
        print(f"m0_count: {f}", file=sys.stderr)
    return 0 if ok and not fails else 1


if __name__ == "__main__":
    sys.exit(main())
