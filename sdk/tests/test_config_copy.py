"""Settings survive a firmware upload: host copies of a board's configuration, kept and restored.

On the virtual DeltaHand, `upload` erases the stored configuration and resets, as bossac
--erase does to the Feather; on the virtual TeleHand, an EEPROM erase is a chip erase
(the uid, kept in EEPROM, is new afterwards: the copy is found by USB serial number).
"""

from __future__ import annotations

import json
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tilde_sdk.clients.telehand import TeleHand
from tilde_sdk.link import config_copy as cc
from tilde_sdk.link.device import Device
from tilde_sdk.protocol import messages as m
from tilde_sdk.sim import VirtualDeltaHand, VirtualTeleHand
from tilde_sdk.tools.flash import FlashPlan, flash_keeping_config, read_envs

REPO = Path(__file__).resolve().parents[2]
KP = m.PARAMS[int(m.ParamId.KP)].default_for(0)


@pytest.fixture
def hand(tmp_path: Path) -> Iterator[VirtualDeltaHand]:
    with VirtualDeltaHand(mode="realtime", storage=tmp_path / "hand.flash") as h:
        yield h


def configure(dev: Device) -> None:
    dev.set_param("KP", 4321, 3)
    dev.set_param("TARGET_MAX_UM", 20000, 5)
    dev.set_param("TARGET_MIN_UM", 19500, 5)  # above today's max of the others: order matters on restore
    dev.set_param("SLEW_UM_PER_S", 30000)


def configured(dev: Device) -> bool:
    return (
        dev.get_param("KP", 3) == 4321
        and dev.get_param("TARGET_MIN_UM", 5) == 19500
        and dev.get_param("TARGET_MAX_UM", 5) == 20000
        and dev.get_param("SLEW_UM_PER_S") == 30000
    )


def test_a_save_keeps_a_copy_and_an_upload_loses_nothing(hand: VirtualDeltaHand, tmp_path: Path) -> None:
    with Device(hand.host, timeout=1.0) as dev:
        configure(dev)
        dev.store_config()  # CONFIG_STORE SAVE: the board's flash, and a host copy
        assert dev.info is not None
        path = cc.copy_path("deltahand", bytes(dev.info.board_uid).hex())
    doc = json.loads(path.read_text())
    assert doc["values"]["KP"][3] == 4321 and doc["values"]["SLEW_UM_PER_S"] == [30000]
    assert set(doc["values"]) == {p.name for p in cc.params_of("deltahand")}
    hand.upload()  # what `pio run -t upload` does to the Feather: the stored rows are gone
    with Device(hand.host, timeout=1.0) as dev:
        assert cc.needs_restore(dev) and dev.get_param("KP", 3) == KP  # defaults: the settings are lost
        copy = cc.find_copy(dev)
        assert copy is not None and copy.path == path
        changed = cc.restore_copy(dev, copy)
        assert any(line.startswith("TARGET_MIN_UM") for line in changed) and configured(dev)
    hand.reset()  # restored means stored on the board again, not just in force
    with Device(hand.host, timeout=1.0) as dev:
        assert configured(dev) and not cc.needs_restore(dev)


def fake_pio(tmp_path: Path) -> str:
    pio = tmp_path / "pio"
    pio.write_text("#!/bin/sh\nexit 0\n")
    pio.chmod(0o755)
    return str(pio)


def plan_for(port: str) -> FlashPlan:
    env = read_envs(REPO)["deltahand"]
    return FlashPlan(("pio", "run", "-e", "deltahand", "-t", "upload", "--upload-port", port), env, port, REPO)


def test_flash_keeps_the_configuration_and_offers_it_back(hand: VirtualDeltaHand, tmp_path: Path) -> None:
    with Device(hand.host, timeout=1.0) as dev:
        configure(dev)
        dev.store_config(keep_copy=False)  # stored on the board only: flash must make the copy itself
    asked: list[list[str]] = []

    def upload(cmd: list[str], check: bool) -> subprocess.CompletedProcess[bytes]:
        hand.upload()
        return subprocess.CompletedProcess(cmd, 0)

    def ask(lines: list[str]) -> bool:
        asked.append(lines)
        return True

    result = flash_keeping_config(plan_for(hand.host), ask=ask, pio=fake_pio(tmp_path), run=upload, wait_s=5)
    assert result.returncode == 0 and result.copy is not None and result.copy.is_file()
    assert asked and any(line.startswith("KP:") for line in asked[0])
    assert result.restored is not None and "restored" in result.notes[-1]
    with Device(hand.host, timeout=1.0) as dev:
        assert configured(dev)


def test_flash_restores_nothing_without_consent(hand: VirtualDeltaHand, tmp_path: Path) -> None:
    with Device(hand.host, timeout=1.0) as dev:
        configure(dev)
        dev.store_config()

    def upload(cmd: list[str], check: bool) -> subprocess.CompletedProcess[bytes]:
        hand.upload()
        return subprocess.CompletedProcess(cmd, 0)

    result = flash_keeping_config(plan_for(hand.host), ask=lambda lines: False, pio=fake_pio(tmp_path), run=upload)
    assert result.restored is None and "tilde config restore" in result.notes[-1]
    with Device(hand.host, timeout=1.0) as dev:
        assert dev.get_param("KP", 3) == KP and cc.needs_restore(dev)
    # An upload that keeps the stored record (the Mega's bootloader keeps EEPROM) asks nothing.
    result = flash_keeping_config(
        plan_for(hand.host), ask=lambda lines: pytest.fail("asked"), pio=fake_pio(tmp_path), run=_no_erase(hand)
    )
    assert result.restored is None


def _no_erase(hand: VirtualDeltaHand) -> Any:
    def run(cmd: list[str], check: bool) -> subprocess.CompletedProcess[bytes]:
        with Device(hand.host, timeout=1.0) as dev:
            dev.store_config(keep_copy=False)  # whatever it holds is stored again, then a reset
        hand.reset()
        return subprocess.CompletedProcess(cmd, 0)

    return run


def test_a_telehand_whose_eeprom_was_erased_is_found_by_usb_serial(tmp_path: Path) -> None:
    with VirtualTeleHand(mode="realtime", eeprom=tmp_path / "tele.eeprom") as sim:
        with TeleHand(sim.uart0, timeout=2.0) as tele:
            tele.set_param("FILTER_CUTOFF_HZ", 25)
            tele.set_param("CAL_RAW_MAX", 900, 4)
            tele.store_config(keep_copy=False)
            cc.save_copy(tele, usb_serial="85736323838351F0E1A1")  # the Mega's ATmega16U2 serial
            old_uid = bytes(tele.info.board_uid) if tele.info else b""
        sim.eeprom_erase()  # a chip erase (ISP, `pio run -t bootloader`): the uid goes too
        sim.set_mv(15, sim.get_mv(15) + 1700)  # the floating A15 that seeds a new uid reads otherwise
        sim.reset()
        with TeleHand(sim.uart0, timeout=2.0) as tele:
            assert tele.info is not None and bytes(tele.info.board_uid) != old_uid
            assert cc.needs_restore(tele) and cc.find_copy(tele) is None
            copy = cc.find_copy(tele, usb_serial="85736323838351F0E1A1")
            assert copy is not None
            cc.restore_copy(tele, copy)
            assert tele.get_param("FILTER_CUTOFF_HZ") == 25 and tele.get_param("CAL_RAW_MAX", 4) == 900


def test_a_copy_of_another_kind_or_a_broken_file_is_refused(hand: VirtualDeltaHand, tmp_path: Path) -> None:
    bad = tmp_path / "broken.json"
    bad.write_text("{not json")
    with pytest.raises(cc.ConfigCopyError, match="cannot read"):
        cc.load_copy(bad)
    other = tmp_path / "tele.json"
    other.write_text(json.dumps({"kind": "telehand", "board_uid": "00", "values": {"FILTER_CUTOFF_HZ": [25]}}))
    with Device(hand.host, timeout=1.0) as dev, pytest.raises(cc.ConfigCopyError, match="telehand's copy"):
        cc.restore_copy(dev, cc.load_copy(other))


def test_the_cli_saves_compares_and_restores(hand: VirtualDeltaHand, capsys: pytest.CaptureFixture[str]) -> None:
    from tilde_sdk.cli import main

    with Device(hand.host, timeout=1.0) as dev:
        configure(dev)
    assert main(["config", "save", hand.host]) == 0
    saved = Path(capsys.readouterr().out.strip())
    assert json.loads(saved.read_text())["values"]["KP"][3] == 4321
    hand.upload()
    assert main(["config", "diff", hand.host]) == 0
    assert "KP: [" in capsys.readouterr().out
    assert main(["config", "restore", hand.host]) == 1  # not a terminal, no --yes: nothing written
    with Device(hand.host, timeout=1.0) as dev:
        assert dev.get_param("KP", 3) == KP
    assert main(["config", "restore", hand.host, "--yes"]) == 0
    with Device(hand.host, timeout=1.0) as dev:
        assert configured(dev)
