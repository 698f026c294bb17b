"""Discovery: USB ports identified by VID:PID and serial number (fake port lists and a
fake /dev/serial/by-id), board specs resolved with precise errors, and the registry
of running virtual boards (stale entries ignored and removed)."""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from tilde_sdk.errors import AmbiguousBoardError, BoardNotFoundError, PortOpenError
from tilde_sdk.link import discovery
from tilde_sdk.link import virtual_boards as registry
from tilde_sdk.link.device import Device
from tilde_sdk.link.discovery import find_boards, resolve, resolve_board
from tilde_sdk.link.open_board import open_board
from tilde_sdk.protocol import messages as m
from tilde_sdk.sim import VirtualDeltaHand, VirtualTeleHand, find_binary, find_deltahand_binary, find_elf


@dataclass
class FakePort:
    device: str
    vid: int | None = None
    pid: int | None = None
    serial_number: str | None = None
    description: str = "n/a"
    location: str | None = None
    manufacturer: str | None = None
    product: str | None = None


@pytest.fixture(autouse=True)
def registry_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    d = tmp_path / "registry"
    monkeypatch.setenv("TILDE_REGISTRY_DIR", str(d))
    return d


@pytest.fixture
def usb(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Three boards and a stray adapter; a by-id directory with links to two of them."""
    dev = tmp_path / "dev"
    dev.mkdir()
    for name in ("ttyACM0", "ttyACM1", "ttyACM2", "ttyUSB0", "ttyACM3"):
        (dev / name).touch()
    by_id = tmp_path / "by-id"
    by_id.mkdir()
    (by_id / "usb-Adafruit_Feather_M0_F00D-if00").symlink_to(dev / "ttyACM0")
    (by_id / "usb-Arduino__www.arduino.cc__0042_M3GA-if00").symlink_to(dev / "ttyACM1")
    ports = [
        FakePort(str(dev / "ttyACM0"), 0x239A, 0x800B, "F00D", "Feather M0"),
        FakePort(str(dev / "ttyACM1"), 0x2341, 0x0042, "M3GA", "Arduino Mega 2560"),
        FakePort(str(dev / "ttyACM2"), 0x2341, 0x0010, "OLDMEGA", "Arduino Mega 2560"),
        FakePort(str(dev / "ttyUSB0"), 0x0403, 0x6001, "FTDI1", "FT232R USB UART"),
        FakePort(str(dev / "ttyACM3"), 0x239A, 0x000B, "BOOT1", "Feather M0 bootloader"),
    ]
    monkeypatch.setattr(discovery, "_system_ports", lambda: list(ports))
    monkeypatch.setattr(discovery, "BY_ID_DIR", by_id)
    return dev


def test_usb_boards_are_identified_with_by_id_links(usb: Path) -> None:
    boards = find_boards()
    by_dev = {Path(b.device).name: b for b in boards}
    assert set(by_dev) == {"ttyACM0", "ttyACM1", "ttyACM2", "ttyACM3"}  # the FTDI adapter is unknown
    feather = by_dev["ttyACM0"]
    assert feather.kind == "deltahand" and feather.usb_id == "239A:800B" and feather.serial_number == "F00D"
    assert feather.by_id is not None and feather.url == feather.by_id and "Feather_M0_F00D" in feather.url
    assert feather.spec == "serial:F00D"
    assert by_dev["ttyACM1"].kind == "telehand" and by_dev["ttyACM1"].by_id is not None
    assert by_dev["ttyACM2"].kind == "telehand" and by_dev["ttyACM2"].url == str(usb / "ttyACM2")  # no link
    assert by_dev["ttyACM3"].bootloader and not by_dev["ttyACM3"].openable
    assert "bootloader" in by_dev["ttyACM3"].describe()
    assert [b.serial_number for b in find_boards("telehand")] == ["M3GA", "OLDMEGA"]
    assert [b.serial_number for b in find_boards(m.BoardKind.DELTAHAND)] == ["F00D", "BOOT1"]
    assert [b.device for b in find_boards(serial_number="oldmega")] == [str(usb / "ttyACM2")]
    everything = find_boards(include_unknown=True)
    assert any(b.kind is None and b.serial_number == "FTDI1" for b in everything)
    with pytest.raises(ValueError, match="unknown board kind"):
        find_boards("toaster")


def test_specs_resolve_to_one_port_or_say_precisely_why_not(usb: Path) -> None:
    assert resolve("serial:F00D").endswith("usb-Adafruit_Feather_M0_F00D-if00")
    assert resolve("serial:m3ga").endswith("0042_M3GA-if00")  # serial numbers match case-blind
    assert resolve("239a:800b").endswith("F00D-if00")  # the bootloader port has another pid
    assert resolve("0x2341:0x0010") == str(usb / "ttyACM2")
    assert resolve("deltahand").endswith("F00D-if00")
    # Paths and URLs are opened as they are, described when known.
    b = resolve_board(str(usb / "ttyACM1"))
    assert b.kind == "telehand" and b.url == str(usb / "ttyACM1") and b.serial_number == "M3GA"
    assert resolve("socket://127.0.0.1:5") == "socket://127.0.0.1:5"
    assert resolve("/dev/does-not-exist") == "/dev/does-not-exist"
    with pytest.raises(BoardNotFoundError, match=r"no board matches 'serial:NOPE'.*F00D"):
        resolve("serial:NOPE")
    with pytest.raises(AmbiguousBoardError) as amb:
        resolve("telehand")
    assert len(amb.value.candidates) == 2 and "serial:M3GA" in str(amb.value) and "serial:OLDMEGA" in str(amb.value)
    with pytest.raises(BoardNotFoundError, match="bootloader"):
        resolve("239a:000b")
    with pytest.raises(BoardNotFoundError, match="no running virtual deltahand"):
        resolve("virtual:deltahand")
    with pytest.raises(ValueError, match="needs a serial number"):
        resolve("serial:")
    assert not discovery.is_spec("socket://x:1") and not discovery.is_spec("/dev/ttyACM0")
    assert discovery.is_spec("virtual") and discovery.is_spec("serial:X") and discovery.is_spec("239A:800B")


def test_registry_lists_live_entries_and_removes_stale_ones(registry_dir: Path) -> None:
    live = registry.register("deltahand", os.getpid(), "/dev/pts/99", {"host": "/dev/pts/99"})
    dead_proc = subprocess.Popen([sys.executable, "-c", "pass"])
    dead_proc.wait()
    dead = registry.register("telehand", dead_proc.pid, "/dev/pts/98")
    (registry_dir / "junk.json").write_text("{not json")
    os.utime(registry_dir / "junk.json", (0, 0))
    assert dead.exists()
    got = registry.entries()
    assert [(e.kind, e.pid, e.host) for e in got] == [("deltahand", os.getpid(), "/dev/pts/99")]
    assert live.exists() and not dead.exists() and not (registry_dir / "junk.json").exists()
    assert registry.entries("telehand") == []
    assert got[0].spec == f"virtual:deltahand:{os.getpid()}"
    # A pid that now belongs to another process (its start time differs) is stale too.
    text = live.read_text().replace('"start_ticks": ', '"start_ticks": 1')
    live.write_text(text)
    assert registry.entries() == []
    registry.unregister(live)


def test_virtual_boards_register_and_resolve(tmp_path: Path) -> None:
    with VirtualDeltaHand(binary=find_deltahand_binary(), mode="realtime", seed=1, log=tmp_path / "d.log") as hand:
        boards = find_boards(include_virtual=True)
        assert [(b.kind, b.url, b.virtual, b.sim_pid) for b in boards] == [("deltahand", hand.host, True, hand.pid)]
        assert resolve("virtual:deltahand") == hand.host
        assert resolve("virtual") == hand.host
        assert resolve(f"virtual:deltahand:{hand.pid}") == hand.host
        with pytest.raises(BoardNotFoundError, match="with pid 1"):
            resolve("virtual:deltahand:1")
        with open_board("virtual:deltahand", timeout=1.0) as dev:
            assert dev.info is not None and dev.info.board_kind == m.BoardKind.VIRTUAL_DELTAHAND
            assert dev.port_name == "virtual:deltahand" and dev.url == hand.host
        second = VirtualDeltaHand(binary=find_deltahand_binary(), mode="realtime", seed=2, log=tmp_path / "e.log")
        with second, pytest.raises(AmbiguousBoardError, match=f"virtual:deltahand:{second.pid}"):
            Device("virtual:deltahand")
        entry = registry.entries("deltahand")[0]
        assert entry.ports["host"] == hand.host and entry.ports["twin"] == hand.twin
        assert entry.ports["control"].startswith("tcp:")
    assert registry.entries() == []  # close() unregisters


def test_virtual_telehand_registers_its_uart0(tmp_path: Path) -> None:
    with VirtualTeleHand(binary=find_binary(), elf=find_elf(), mode="fast", log=tmp_path / "t.log") as tele:
        (b,) = find_boards("telehand")
        assert b.virtual and b.url == tele.uart0 and b.board.startswith("virtual TeleHand")
        with open_board("virtual:telehand", timeout=2.0) as tdev:
            assert tdev.info is not None
            assert tdev.info.board_kind in (m.BoardKind.TELEHAND, m.BoardKind.VIRTUAL_TELEHAND)


def test_open_errors_are_precise() -> None:
    with pytest.raises(PortOpenError, match="no such device"):
        Device("/dev/ttyDOESNOTEXIST")
    with pytest.raises(PortOpenError, match="nothing listens there"):
        Device("socket://127.0.0.1:1")
