"""The generated files are fresh, and a schema change is caught and changes the hash."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tilde_sdk.protocol import SCHEMA_HASH

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from tools.protogen import schema  # noqa: E402
from tools.protogen.__main__ import outputs  # noqa: E402


def _copy_tree(dst: Path) -> Path:
    for rel in ["protocol", "firmware/common/protocol", "firmware/test", "docs", "sdk/tilde_sdk/protocol"]:
        shutil.copytree(ROOT / rel, dst / rel, ignore=shutil.ignore_patterns("__pycache__"))
    return dst


def _check(root: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "tools.protogen", "--check", "--root", str(root)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
    )


def test_generated_files_are_fresh() -> None:
    result = _check(ROOT)
    assert result.returncode == 0, result.stderr


def test_compiled_hash_is_the_schema_hash() -> None:
    assert schema.load(ROOT / "protocol" / "tilde.yaml").hash == SCHEMA_HASH


@pytest.mark.parametrize(
    ("old", "new"),
    [
        (
            '{name: target_um, type: i16, count: 12, unit: um, doc: "actuator',
            '{name: target_um, type: i32, count: 12, unit: um, doc: "actuator',
        ),
        (
            "{name: mcu_time_us, type: u32, unit: us}\n      - {name: position_um",
            "{name: mcu_time_ms, type: u32, unit: us}\n      - {name: position_um",
        ),
        ('unit: um, doc: "actuator positions', 'unit: mm, doc: "actuator positions'),
        ("max: 20000, default: 19000", "max: 20000, default: 18000"),
    ],
    ids=["type", "name", "unit", "param-default"],
)
def test_schema_change_without_regenerating_is_caught(tmp_path: Path, old: str, new: str) -> None:
    root = _copy_tree(tmp_path)
    path = root / "protocol" / "tilde.yaml"
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))
    assert schema.load(path).hash != SCHEMA_HASH
    result = _check(root)
    assert result.returncode == 1
    assert "stale generated files" in result.stderr
    assert "messages.py" in result.stderr and "messages.gen.hpp" in result.stderr


def test_doc_change_keeps_the_hash(tmp_path: Path) -> None:
    root = _copy_tree(tmp_path)
    path = root / "protocol" / "tilde.yaml"
    path.write_text(path.read_text().replace("Opens a session", "Starts a session", 1))
    assert schema.load(path).hash == SCHEMA_HASH
    assert set(outputs(root)) >= {root / "docs/protocol.md"}


def test_schema_errors_are_precise(tmp_path: Path) -> None:
    root = _copy_tree(tmp_path)
    path = root / "protocol" / "tilde.yaml"
    path.write_text(path.read_text().replace("id: 0x11\n", "id: 0x10\n", 1))
    with pytest.raises(schema.SchemaError, match="duplicate 16"):
        schema.load(path)
