"""The schema's behaviour section: checked when loaded, in the hash, rendered for the conformance tests."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import pytest

from tilde_sdk.protocol import SCHEMA_HASH
from tilde_sdk.protocol import behaviour as bh
from tilde_sdk.protocol import messages as m

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from tools.protogen import schema  # noqa: E402
from tools.protogen.__main__ import outputs  # noqa: E402

SET_TARGETS_IDLE = (
    "- {request: SET_TARGETS, boards: [deltahand], modes: [IDLE, TWIN, ESTOP], send: {target_um: 10000}, reply: none"
)


def _schema(tmp_path: Path, old: str, new: str) -> Path:
    shutil.copytree(ROOT / "protocol", tmp_path / "protocol")
    path = tmp_path / "protocol" / "tilde.yaml"
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new, 1))
    return path


def test_a_behaviour_change_changes_the_hash_and_the_rules(tmp_path: Path) -> None:
    path = _schema(tmp_path, SET_TARGETS_IDLE, SET_TARGETS_IDLE.replace("reply: none", "reply: ACK"))
    assert schema.load(path).hash != SCHEMA_HASH
    rendered = outputs(tmp_path, golden=False)[tmp_path / "sdk/tilde_sdk/protocol/behaviour.py"]
    assert "BehaviourRule('deltahand', 'IDLE', 'SET_TARGETS', (('target_um', 10000),), 'ACK'" in rendered


def test_the_prose_keeps_the_hash(tmp_path: Path) -> None:
    path = _schema(tmp_path, "ignored: no reply, no effect", "dropped: no reply, no effect")
    assert schema.load(path).hash == SCHEMA_HASH


@pytest.mark.parametrize(
    ("old", "new", "error"),
    [
        (SET_TARGETS_IDLE, SET_TARGETS_IDLE.replace("[IDLE, TWIN, ESTOP]", "[TWIN, ESTOP]"), "SET_TARGETS in IDLE"),
        (SET_TARGETS_IDLE, SET_TARGETS_IDLE + "}\n    " + SET_TARGETS_IDLE, "two rules for SET_TARGETS"),
        (SET_TARGETS_IDLE, SET_TARGETS_IDLE.replace("reply: none", "reply: NACK"), "names its error"),
        (SET_TARGETS_IDLE, SET_TARGETS_IDLE.replace("reply: none", "reply: MAYBE"), "reply must be one of"),
        (SET_TARGETS_IDLE, SET_TARGETS_IDLE.replace("target_um", "targets"), "has no field targets"),
        (SET_TARGETS_IDLE, SET_TARGETS_IDLE.replace("[deltahand]", "[telehand]"), "not a request of the telehand"),
        ("send: {param: KP, index: 11}", "send: {param: KPP, index: 11}", "unknown name 'KPP'"),
        ("detail: CONTROL_HZ,", "detail: CONTROL,", "a NACK's detail"),
        ("write_modes: [IDLE], limited_by: [I2C_KHZ", "write_modes: [IDEL], limited_by: [I2C_KHZ", "IDEL"),
        ("limited_by: [CONTROL_HZ], doc", "limited_by: [CTRL_HZ], doc", "CTRL_HZ"),
        ("{check: crc, counter: err_crc", "{check: crc, counter: err_crcs", "err_crcs is not a STATS field"),
    ],
    ids=[
        "mode-uncovered",
        "duplicate",
        "nack-without-error",
        "unknown-reply",
        "unknown-field",
        "not-that-boards-request",
        "unknown-param",
        "bad-detail",
        "unknown-write-mode",
        "unknown-limited-by",
        "unknown-counter",
    ],
)
def test_schema_errors_name_the_rule(tmp_path: Path, old: str, new: str, error: str) -> None:
    with pytest.raises(schema.SchemaError, match=error):
        schema.load(_schema(tmp_path, old, new))


def test_every_request_of_every_board_has_a_rule_in_every_mode() -> None:
    for board, requests in bh.BOARD_REQUESTS.items():
        for req in requests:
            for mode in bh.BOARD_MODES[board]:
                assert any((r.board, r.mode, r.request) == (board, mode, req) and not r.fresh for r in bh.RULES), (
                    f"{board} {req} {mode}"
                )


def test_write_modes_reach_the_sdk_and_the_firmware() -> None:
    assert m.PARAMS[m.ParamId.CONTROL_HZ].write_modes == ("IDLE",)
    assert m.PARAMS[m.ParamId.KP].write_modes == ()
    hpp = (ROOT / "firmware/common/protocol/messages.gen.hpp").read_text()
    assert "    case param::kControlHz:\n      return 0x01U;" in hpp
    assert "    case param::kKp:\n      return" not in hpp
