"""The SDK's layers, as docs/sdk.md draws them: each folder imports only the layers it may, no
import cycle anywhere (deferred and TYPE_CHECKING imports count), and `import tilde_sdk` loads
no simulator module. Read from the source with `ast`, so a new import anywhere is seen."""

from __future__ import annotations

import ast
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

SDK = Path(__file__).resolve().parents[1] / "tilde_sdk"
TOP = "tilde_sdk"

# Layer -> the layers it may import (besides itself). The root's small modules are layers of their own.
ALLOWED: dict[str, set[str]] = {
    "protocol": set(),
    "errors": {"protocol"},
    "paths": set(),
    "desired_source": set(),
    "link": {"protocol", "errors"},
    "hand": {"protocol", "errors"},
    "camera": {"errors"},
    "clients": {"link", "hand", "protocol", "errors"},
    "twin": {"clients", "link", "hand", "protocol", "errors"},
    "recorder": {"clients", "link", "camera", "protocol", "errors", "desired_source"},
    "dataset": {"recorder", "protocol", "errors", "desired_source"},
    "world": {"hand", "camera", "protocol", "errors"},
    "sim": {"world", "clients", "link", "hand", "camera", "protocol", "errors", "paths"},
    "tools": {"sim", "world", "dataset", "recorder", "twin", "clients", "link", "hand", "camera"}
    | {"protocol", "errors", "paths", "desired_source"},
    "cli": {"*"},
    "__init__": {"clients", "link", "hand", "twin", "errors"},
}


def modules() -> dict[str, Path]:
    out = {}
    for f in SDK.rglob("*.py"):
        parts = list(f.relative_to(SDK.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = f
    return out


def imports(mod: str, path: Path, known: dict[str, Path]) -> Iterator[tuple[str, int]]:
    """Every tilde_sdk module `mod` imports, wherever the import statement stands."""
    is_pkg = path.name == "__init__.py"
    pkg = mod.split(".") if is_pkg else mod.split(".")[:-1]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == TOP:
                    yield a.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = ".".join(pkg[: len(pkg) - node.level + 1] + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            if base.split(".")[0] != TOP:
                continue
            for a in node.names:
                sub = f"{base}.{a.name}"
                yield (sub if sub in known else base), node.lineno


def layer(mod: str) -> str:
    parts = mod.split(".")
    if len(parts) == 1:
        return "__init__"
    return parts[1]


def graph() -> dict[str, set[str]]:
    known = modules()
    return {m: {t for t, _ in imports(m, p, known) if t in known and t != m} for m, p in known.items()}


def test_every_layer_imports_only_what_it_may() -> None:
    known = modules()
    wrong = []
    for mod, path in known.items():
        here = layer(mod)
        allowed = ALLOWED[here]
        for target, line in imports(mod, path, known):
            there = layer(target)
            if there != here and "*" not in allowed and there not in allowed:
                wrong.append(f"{path.relative_to(SDK.parent)}:{line}: {here} imports {target} ({there})")
    assert not wrong, "imports across the layers docs/sdk.md forbids:\n" + "\n".join(wrong)


def test_no_import_cycle_deferred_or_not() -> None:
    g = graph()
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    cycles: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in g[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    sys.setrecursionlimit(10_000)
    for v in g:
        if v not in index:
            visit(v)
    assert not cycles, "import cycles: " + "; ".join(" <-> ".join(c) for c in cycles)


def test_importing_the_sdk_loads_no_simulator() -> None:
    code = (
        "import sys, tilde_sdk; "
        "print(','.join(m for m in sys.modules if m.startswith(('tilde_sdk.sim', 'tilde_sdk.world', 'mujoco'))))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "", f"import tilde_sdk loaded {out}"


def test_the_checks_see_a_forbidden_import_and_a_cycle(tmp_path: Path) -> None:
    # The checks themselves: the link importing a client is caught, and so is a deferred cycle.
    known = {"tilde_sdk.link.a": tmp_path / "a.py", "tilde_sdk.clients.b": tmp_path / "b.py"}
    known["tilde_sdk.link.a"].write_text("def f():\n    from ..clients import b\n")
    known["tilde_sdk.clients.b"].write_text("from ..link.a import f\n")
    got = {m: {t for t, _ in imports(m, p, known)} for m, p in known.items()}
    assert got == {"tilde_sdk.link.a": {"tilde_sdk.clients.b"}, "tilde_sdk.clients.b": {"tilde_sdk.link.a"}}
    assert "clients" not in ALLOWED[layer("tilde_sdk.link.a")]
