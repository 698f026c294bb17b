"""examples/minimal_client.py, a client written from docs/protocol.md alone, drives the virtual
DeltaHand; the worked frame in docs/client.md is what both it and the SDK encode."""

from __future__ import annotations

import ast
import json
import re
import subprocess
import sys
from pathlib import Path

from tilde_sdk.protocol import encode
from tilde_sdk.protocol import messages as m
from tilde_sdk.sim import VirtualDeltaHand

ROOT = Path(__file__).resolve().parents[2]
CLIENT = ROOT / "examples" / "minimal_client.py"


def documented_hash() -> int:
    """The schema hash as a reader finds it in docs/protocol.md."""
    found = re.search(r"schema hash \*\*0x([0-9A-F]+)\*\*", (ROOT / "docs" / "protocol.md").read_text())
    assert found, "docs/protocol.md names no schema hash"
    return int(found.group(1), 16)


def test_it_imports_nothing_of_the_sdk_and_stays_short() -> None:
    tree = ast.parse(CLIENT.read_text())
    mods = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    mods |= {n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert not any(x.startswith("tilde") for x in mods), mods
    assert len(CLIENT.read_text().splitlines()) < 150


def test_the_worked_frame_is_what_both_encoders_write() -> None:
    sys.path.insert(0, str(CLIENT.parent))
    try:
        import minimal_client as mc
    finally:
        sys.path.remove(str(CLIENT.parent))
    wire = mc.frame(0x20, 1, bytes([1]))
    assert wire == encode(m.SetMode(int(m.Mode.POSITION)), 1)
    doc = (ROOT / "docs" / "client.md").read_text()
    assert f"| on the wire | `{wire.hex(' ').upper()}` |" in doc
    assert mc.cobs_decode(wire[:-1]) == bytes.fromhex("01200100 01 02AB".replace(" ", ""))


def test_it_drives_the_virtual_deltahand() -> None:
    with VirtualDeltaHand(mode="realtime") as sim:
        cmd = [sys.executable, str(CLIENT), sim.host, "--schema-hash", hex(documented_hash()), "--target-mm", "12"]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    assert out["info"]["board_kind"] == int(m.BoardKind.VIRTUAL_DELTAHAND)
    assert out["info"]["schema_hash"] == m.SCHEMA_HASH
    state = out["state"]
    assert state["mode"] == int(m.Mode.POSITION) and state["fault_flags"] == 0
    assert all(abs(p - 12000) < 600 for p in state["position_um"]), state["position_um"]
