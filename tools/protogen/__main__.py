"""python -m tools.protogen [--check]: render or verify every generated file."""

from __future__ import annotations

import argparse
import difflib
import sys
from pathlib import Path

from . import render_behaviour, render_cpp, render_docs, render_golden, render_py
from .schema import SchemaError, load

REPO = Path(__file__).resolve().parents[2]
STALE_GOLDEN: list[Path] = []


def outputs(root: Path, golden: bool = True) -> dict[Path, str]:
    """Every generated file under `root`, rendered from root/protocol/."""
    s = load(root / "protocol" / "tilde.yaml")
    out = {
        root / "firmware/common/protocol/messages.gen.hpp": render_cpp.render_messages(s),
        root / "firmware/common/protocol/reflect.gen.hpp": render_cpp.render_reflect(s),
        root / "sdk/tilde_sdk/protocol/messages.py": render_py.render_messages(s),
        root / "sdk/tilde_sdk/protocol/behaviour.py": render_behaviour.render_py(s),
        root / "docs/protocol.md": render_docs.render(s),
    }
    golden_json = root / "protocol" / "golden.json"
    if golden and golden_json.exists():
        try:
            out[root / "firmware/test/golden.gen.hpp"] = render_golden.render(s, golden_json)
        except render_golden.GoldenStaleError as exc:
            print(exc, file=sys.stderr)
            STALE_GOLDEN.append(golden_json)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--check", action="store_true", help="fail if a generated file is stale; write nothing")
    ap.add_argument("--hash", action="store_true", help="print the schema hash and exit")
    ap.add_argument("--no-golden", action="store_true", help="skip the golden header (used by `make golden`)")
    ap.add_argument("--root", type=Path, default=REPO, help="repository root (default: this checkout)")
    args = ap.parse_args()
    root: Path = args.root.resolve()
    try:
        if args.hash:
            print(f"0x{load(root / 'protocol' / 'tilde.yaml').hash:08X}")
            return 0
        files = outputs(root, golden=not args.no_golden)
    except SchemaError as exc:
        print(f"protocol/tilde.yaml: {exc}", file=sys.stderr)
        return 2
    stale = list(STALE_GOLDEN)
    for path, text in files.items():
        old = path.read_text(encoding="utf-8") if path.exists() else None
        if old == text:
            continue
        if args.check:
            stale.append(path)
            diff = difflib.unified_diff(
                (old or "").splitlines(), text.splitlines(), str(path), "regenerated", lineterm="", n=1
            )
            sys.stderr.write("\n".join(list(diff)[:20]) + "\n")
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text, encoding="utf-8")
            print(f"wrote {path.relative_to(root)}")
    if stale:
        names = ", ".join(str(p.relative_to(root)) for p in stale)
        fix = "make golden" if STALE_GOLDEN else "make generate"
        print(f"stale generated files: {names}\nrun `{fix}` and commit the result", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
