"""Fails when a doctest case prints more than a limit under the success reporter.

`pio test -e native` runs doctest with `--success` (PlatformIO reads per-check results)
and parses each case's output in time that grows with the square of its size: a case
that checks inside a 3000-step loop printed 22 MB and the run never finished. This runs
a doctest binary the same way and measures every case.

    python tools/check_case_output.py build/native/.../tilde_tests_pio_layout --max-kb 100
    python tools/check_case_output.py --from-file output.txt      # an output already captured
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

# doctest's console reporter opens each case with a rule, the file:line, then "TEST CASE:".
_CASE = re.compile(rb"^=+\r?\n[^\n]*\r?\nTEST CASE:  ?(?P<name>[^\r\n]*)\r?$", re.MULTILINE)


def case_sizes(output: bytes) -> list[tuple[str, int]]:
    """(case name, bytes printed for it) in the order the cases ran."""
    heads = list(_CASE.finditer(output))
    sizes = []
    for k, h in enumerate(heads):
        end = heads[k + 1].start() if k + 1 < len(heads) else len(output)
        sizes.append((h.group("name").decode("utf-8", "replace"), end - h.start()))
    return sizes


def run_success(binary: Path) -> bytes:
    """The binary's output under the success reporter, as PlatformIO runs it."""
    done = subprocess.run([str(binary), "--success", "--no-exitcode=false"], capture_output=True, check=False)
    if done.returncode != 0:
        sys.stderr.write(done.stdout.decode("utf-8", "replace")[-4000:])
        raise SystemExit(f"{binary} failed (exit {done.returncode}) under --success")
    return done.stdout + done.stderr


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("binary", nargs="?", type=Path, help="a doctest test binary")
    ap.add_argument("--from-file", type=Path, help="read captured output instead of running a binary")
    ap.add_argument("--max-kb", type=float, default=100.0, help="largest output one case may print (default 100)")
    args = ap.parse_args(argv)
    if (args.binary is None) == (args.from_file is None):
        ap.error("give a binary or --from-file")
    output = args.from_file.read_bytes() if args.from_file else run_success(args.binary)
    sizes = case_sizes(output)
    if not sizes:
        print("check_case_output: no doctest case found in the output", file=sys.stderr)
        return 1
    limit = int(args.max_kb * 1000)
    over = [(n, s) for n, s in sizes if s > limit]
    worst = max(sizes, key=lambda x: x[1])
    total = sum(s for _, s in sizes)
    print(
        f"check_case_output: {len(sizes)} cases, {total / 1e3:.0f} KB in all; "
        f"largest {worst[1] / 1e3:.1f} KB ({worst[0]})"
    )
    for name, size in over:
        print(f"  {size / 1e3:.1f} KB > {args.max_kb:g} KB: {name} (check once after the loop: test_util::FirstFail)")
    return 1 if over else 0


if __name__ == "__main__":
    raise SystemExit(main())
