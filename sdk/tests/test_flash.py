"""`tilde flash` and tilde_sdk.tools.flash: the pio command, board detection, a missing pio."""

from __future__ import annotations

import os
import stat
from collections.abc import Iterator
from pathlib import Path

import pytest

from tilde_sdk.cli import main
from tilde_sdk.link.discovery import BoardPort
from tilde_sdk.sim import VirtualDeltaHand
from tilde_sdk.tools.flash import FlashError, PioNotFoundError, find_pio, plan_flash, read_envs

REPO = Path(__file__).resolve().parents[2]
FEATHER = BoardPort(
    url="/dev/serial/by-id/usb-Adafruit_Feather_M0_AB12-if00",
    device="/dev/ttyACM0",
    kind="deltahand",
    board="Adafruit Feather M0",
    vid=0x239A,
    pid=0x800B,
    serial_number="AB12",
)
MEGA = BoardPort(url="/dev/ttyACM1", device="/dev/ttyACM1", kind="telehand", vid=0x2341, pid=0x0042)
CLONE = BoardPort(url="/dev/ttyUSB0", device="/dev/ttyUSB0", kind="telehand", vid=0x1A86, pid=0x7523, clone=True)


@pytest.fixture
def no_pio(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """PATH and HOME without any PlatformIO."""
    empty = tmp_path / "bin"
    empty.mkdir()
    monkeypatch.setenv("PATH", str(empty))
    monkeypatch.setenv("HOME", str(tmp_path))
    yield empty


def test_envs_come_from_platformio_ini() -> None:
    envs = read_envs(REPO)
    assert {k: v.board for k, v in envs.items()} == {"telehand": "megaatmega2560", "deltahand": "adafruit_feather_m0"}


def test_plan_builds_the_pio_upload_command() -> None:
    plan = plan_flash("deltahand", "/dev/ttyACM0", project=REPO, boards=[])
    assert plan.command == (
        "pio", "run", "-d", str(REPO), "-e", "deltahand", "-t", "upload", "--upload-port", "/dev/ttyACM0",
    )  # fmt: skip
    assert plan.shell() == f"pio run -d {REPO} -e deltahand -t upload --upload-port /dev/ttyACM0"
    # An env may be named by its board.
    assert plan_flash("megaatmega2560", "/dev/ttyACM1", project=REPO, boards=[]).env.name == "telehand"


def test_board_detection_picks_env_and_port() -> None:
    plan = plan_flash(project=REPO, boards=[FEATHER])
    assert plan.env.name == "deltahand" and plan.port == FEATHER.url
    plan = plan_flash(port="/dev/ttyACM1", project=REPO, boards=[FEATHER, MEGA])
    assert plan.env.name == "telehand" and plan.command[-2:] == ("--upload-port", "/dev/ttyACM1")
    plan = plan_flash("telehand", project=REPO, boards=[FEATHER, MEGA])
    assert plan.port == "/dev/ttyACM1"
    # No such board connected: no --upload-port, PlatformIO looks for it.
    plan = plan_flash("telehand", project=REPO, boards=[FEATHER])
    assert plan.port is None and "--upload-port" not in plan.command


def test_undecidable_plans_say_why() -> None:
    with pytest.raises(FlashError, match="Pass --env"):
        plan_flash(project=REPO, boards=[FEATHER, MEGA])
    with pytest.raises(FlashError, match="Pass --env"):
        plan_flash(project=REPO, boards=[CLONE])  # a clone's USB id is only a guess
    with pytest.raises(FlashError, match="pass --port"):
        plan_flash("deltahand", project=REPO, boards=[FEATHER, BoardPort(**{**FEATHER.__dict__, "url": "/dev/x"})])
    with pytest.raises(FlashError, match=r"known: telehand \(megaatmega2560\), deltahand"):
        plan_flash("uno", "/dev/ttyACM0", project=REPO, boards=[])


def test_board_without_usb_id_is_recognised_by_handshake() -> None:
    with VirtualDeltaHand() as sim:
        plan = plan_flash(port=sim.host, project=REPO, boards=[])
    assert plan.env.name == "deltahand" and plan.port == sim.host


def test_missing_pio_is_a_precise_error(no_pio: Path) -> None:
    with pytest.raises(PioNotFoundError) as exc:
        find_pio()
    msg = str(exc.value)
    assert "`pio` command was not found" in msg and "pip install 'tilde_sdk[flash]'" in msg and "--dry-run" in msg


def test_cli_dry_run_prints_the_command_without_pio(no_pio: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["flash", "--dry-run", "--env", "deltahand", "--port", "/dev/ttyACM0", "--project-dir", str(REPO)])
    out = capsys.readouterr().out
    assert rc == 0
    assert out.strip() == f"pio run -d {REPO} -e deltahand -t upload --upload-port /dev/ttyACM0"


def test_cli_without_pio_fails_with_the_install_hint(no_pio: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["flash", "--env", "telehand", "--port", "/dev/ttyACM1", "--project-dir", str(REPO)])
    err = capsys.readouterr().err
    assert rc == 1
    assert "PlatformIO's `pio` command was not found" in err and "tilde_sdk[flash]" in err


def test_cli_runs_pio_with_the_planned_arguments(no_pio: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = no_pio / "args.txt"
    pio = no_pio / "pio"
    pio.write_text(f'#!/bin/sh\nprintf "%s\\n" "$@" > {log}\nexit 7\n')
    pio.chmod(pio.stat().st_mode | stat.S_IXUSR)
    rc = main(["flash", "--env", "telehand", "--port", "/dev/ttyACM1", "--project-dir", str(REPO)])
    assert rc == 7  # pio's own exit status
    assert log.read_text().split() == ["run", "-d", str(REPO), "-e", "telehand", "-t", "upload", "--upload-port",
                                       "/dev/ttyACM1"]  # fmt: skip
    assert os.environ["PATH"] == str(no_pio)
