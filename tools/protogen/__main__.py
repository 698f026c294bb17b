"""python -m tools.protogen [--check]: render or verify every generated file."""

from __future__ import annotations

import argparse
import difflib
import sys
from pathlib import Path

from . import render_cpp, render_docs, render_golden, render_py
from .schema import SchemaError, load

ROOT = Path(__file__).resolve().parents[2]
SCHEMA = ROOT / "protocol" / "tilde.yaml"
GOLDEN = ROOT / "protocol" / "golden.json"


def outputs() -> dict[Path, str]:
    s = load(SCHEMA)
    out = {
        ROOT / "firmware/common/protocol/messages.gen.hpp": render_cpp.render_messages(s),
        ROOT / "firmware/common/protocol/reflect.gen.hpp": render_cpp.render_reflect(s),
        ROOT / "sdk/tilde_sdk/protocol/messages.py": render_py.render_messages(s),
        ROOT / "docs/protocol.md": render_docs.render(s),
    }
    if GOLDEN.exists():
        out[ROOT / "firmware/test/golden.gen.hpp"] = render_golden.render(s, GOLDEN)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--check", action="store_true", help="fail if a generated file is stale; write nothing")
    ap.add_argument("--hash", action="store_true", help="print the schema hash and exit")
    args = ap.parse_args()
    try:
        if args.hash:
            print(f"0x{load(SCHEMA).hash:08X}")
            return 0
        files = outputs()
    except SchemaError as exc:
        print(f"protocol/tilde.yaml: {exc}", file=sys.stderr)
        return 2
    stale = []
    for path, text in files.items():
        old = path.read_text(encoding="utf-8") if path.exists() else None
        if old == text:
            continue
        if args.check:
            stale.append(path)
            diff = difflib.unified_diff((old or "").splitlines(), text.splitlines(), str(path), "regenerated", lineterm="", n=1)
            sys.stderr.write("\n".join(list(diff)[:20]) + "\n")
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text, encoding="utf-8")
            print(f"wrote {path.relative_to(ROOT)}")
    if stale:
        names = ", ".join(str(p.relative_to(ROOT)) for p in stale)
        print(f"stale generated files: {names}\nrun `make generate` and commit the result", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
