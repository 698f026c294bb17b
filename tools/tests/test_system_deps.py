"""tools/system_deps.sh installs what a job lacks, saying what and why, through sudo when not root.

Runs the real script with stand-ins for dpkg-query, apt-get, sudo and id on PATH, so
nothing is installed here.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "tools" / "system_deps.sh"

FAKES = {
    # Installed unless named in $FAKE_MISSING (space separated).
    "dpkg-query": 'pkg="${@: -1}"; for m in $FAKE_MISSING; do [ "$m" = "$pkg" ] && exit 1; done; '
    'printf "install ok installed"',
    "apt-get": 'echo "apt-get $*" >> "$FAKE_LOG"',
    "sudo": 'echo "sudo" >> "$FAKE_LOG"; exec "$@"',
    "id": 'echo "$FAKE_UID"',
}


def run(tmp_path: Path, job: str, missing: str, uid: int = 0, **env: str) -> tuple[int, str, list[str]]:
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir(exist_ok=True)
    for name, body in FAKES.items():
        f = bin_dir / name
        f.write_text(f"#!/usr/bin/env bash\n{body}\n")
        f.chmod(0o755)
    log = tmp_path / "log"
    log.write_text("")
    full = {
        **os.environ,
        "PATH": f"{bin_dir}:{os.environ['PATH']}",
        "FAKE_MISSING": missing,
        "FAKE_LOG": str(log),
        "FAKE_UID": str(uid),
        **env,
    }
    done = subprocess.run(["bash", str(SCRIPT), job], env=full, capture_output=True, text=True, check=False)
    return done.returncode, done.stdout + done.stderr, log.read_text().splitlines()


def test_nothing_missing_is_silent_and_installs_nothing(tmp_path: Path) -> None:
    rc, out, log = run(tmp_path, "test", "")
    assert (rc, out, log) == (0, "", [])


def test_missing_packages_are_named_with_their_reason_and_installed(tmp_path: Path) -> None:
    rc, out, log = run(tmp_path, "test", "clang qemu-system-arm")
    assert rc == 0
    assert "installing 2 Debian packages that `make test` needs" in out
    assert "libFuzzer" in out and "Cortex-M0 test image" in out  # the why, per package
    assert log[0] == "apt-get update -q"
    assert log[1].startswith("apt-get install -y -q --no-install-recommends")
    assert log[1].split()[-2:] == ["qemu-system-arm", "clang"]


def test_not_root_goes_through_sudo(tmp_path: Path) -> None:
    rc, out, log = run(tmp_path, "test", "cmake", uid=1000)
    assert rc == 0 and "through sudo" in out
    assert log == ["sudo", "apt-get update -q", "sudo", log[3]] and log[3].endswith(" cmake")


def test_the_demo_needs_no_cross_compilers(tmp_path: Path) -> None:
    rc, out, log = run(tmp_path, "demo", "clang gcc-arm-none-eabi qemu-system-arm")
    assert (rc, out, log) == (0, "", [])
    rc, out, log = run(tmp_path, "demo", "simavr")
    assert rc == 0 and "simavr" in log[1]


def test_no_install_only_reports(tmp_path: Path) -> None:
    rc, out, log = run(tmp_path, "test", "doctest-dev", TILDE_NO_INSTALL="1")
    assert rc == 1 and log == []
    assert "doctest-dev" in out and "sudo apt-get install doctest-dev" in out
