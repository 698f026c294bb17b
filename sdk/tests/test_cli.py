"""The `tilde` CLI, run in-process (`main([...])`) against the virtual boards.

The boards are the real firmware on the virtual TeleHand (simavr) and the virtual
DeltaHand (`make native` builds both; missing binaries fail the tests). The virtual
boards' registry is a temporary folder, so `tilde list` sees these boards only.
"""

from __future__ import annotations

import json
import os
import re
import select
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from tilde_sdk.cli import main
from tilde_sdk.cli.render import info_table
from tilde_sdk.link.device import Device
from tilde_sdk.protocol import messages as m
from tilde_sdk.sim import VirtualDeltaHand, VirtualTeleHand
from tilde_sdk.sim.rig import VirtualRig, sine_pose
from tilde_sdk.tools.monitor import BoardInfo, Monitor, connect

REPO = Path(__file__).resolve().parents[2]
COMMANDS = ("list", "info", "monitor", "calibrate", "teleop", "record", "replay", "plot", "view", "dataset", "sim",
            "fuzz", "flash")  # fmt: skip


@pytest.fixture(scope="module")
def registry(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    path = tmp_path_factory.mktemp("registry")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("TILDE_REGISTRY_DIR", str(path))
        yield path


@pytest.fixture(scope="module")
def deltahand(registry: Path) -> Iterator[VirtualDeltaHand]:
    with VirtualDeltaHand(seed=1) as sim:
        yield sim


@pytest.fixture(scope="module")
def telehand(registry: Path) -> Iterator[VirtualTeleHand]:
    with VirtualTeleHand() as sim:
        yield sim


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_help_names_every_command(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = run(capsys, "--help")
    assert rc == 0
    for cmd in COMMANDS:
        assert re.search(rf"^\s+{cmd}\b", out, re.M), cmd
    assert run(capsys, "no-such-command")[0] == 2


def test_list_shows_the_virtual_boards(
    capsys: pytest.CaptureFixture[str], deltahand: VirtualDeltaHand, telehand: VirtualTeleHand
) -> None:
    rc, out, _ = run(capsys, "list")
    assert rc == 0
    dh = next(line for line in out.splitlines() if deltahand.host in line)
    th = next(line for line in out.splitlines() if telehand.uart0 in line)
    assert "deltahand" in dh and "virtual DeltaHand" in dh
    assert "telehand" in th and "virtual TeleHand" in th


def test_info_shows_the_board(capsys: pytest.CaptureFixture[str], deltahand: VirtualDeltaHand) -> None:
    with Device(deltahand.host) as dev:
        assert dev.info is not None
        uid = bytes(dev.info.board_uid).hex()
    rc, out, _ = run(capsys, "info", deltahand.host)
    assert rc == 0
    assert "VIRTUAL_DELTAHAND" in out and f"0x{m.SCHEMA_HASH:08X} (matches this SDK)" in out and uid in out
    assert "JOINT_STATE" in out and "TWIN_SINK" in out  # capabilities, by name


def test_info_of_the_telehand_by_spec(capsys: pytest.CaptureFixture[str], telehand: VirtualTeleHand) -> None:
    rc, out, _ = run(capsys, "info", "virtual:telehand")
    assert rc == 0 and "TELEHAND" in out and "SLIDERS" in out and telehand.uart0 in out


def test_info_reports_a_schema_mismatch(capsys: pytest.CaptureFixture[str]) -> None:
    info = m.Info(board_kind=1, fw_major=9, protocol_version=m.PROTOCOL_VERSION, schema_hash=m.SCHEMA_HASH ^ 1)
    bi = BoardInfo.from_info("/dev/ttyACM0", info)
    assert not bi.schema_match and "protocol mismatch" in bi.mismatch
    from rich.console import Console

    con = Console(width=200, record=True)
    con.print(info_table(bi))
    assert "MISMATCH" in con.export_text()


def test_monitor_deltahand_for_a_second(capsys: pytest.CaptureFixture[str], deltahand: VirtualDeltaHand) -> None:
    t0 = time.monotonic()
    rc, out, _ = run(capsys, "monitor", deltahand.host, "--seconds", "1")
    assert rc == 0 and time.monotonic() - t0 < 10
    found = re.search(r"JOINT_STATE\s*│\s*(\d+)\s*│\s*([\d.]+)", out)
    assert found, out
    assert int(found.group(1)) > 100 and float(found.group(2)) > 100.0  # 250 Hz nominal
    assert "mode IDLE" in out and "no faults latched" in out
    joints = re.findall(r"^│ (\d+)\s+│ (\d)\s+│.*│ ([\d.]+)\s+│ ([\d.]+)\s+│", out, re.M)
    assert [int(j) for j, *_ in joints] == list(range(12))
    assert all(int(f) == int(j) // 3 for j, f, *_ in joints)
    assert all(0.0 <= float(v) <= 20.0 for *_, v, _t in joints)
    assert out.endswith("\n")


def test_monitor_telehand_once(capsys: pytest.CaptureFixture[str], telehand: VirtualTeleHand) -> None:
    rc, out, _ = run(capsys, "monitor", telehand.uart0, "--once")
    assert rc == 0
    assert re.search(r"SLIDERS\s*│\s*\d+\s*│\s*[\d.]+", out) and "TELEHAND" in out


def test_monitor_names_faults_with_their_reasons(registry: Path) -> None:
    with VirtualDeltaHand() as sim, connect(sim.host) as hand:
        mon = Monitor(hand)
        hand.wait_for(m.JointState)
        assert mon.snapshot().faults == ()
        hand.set_mode(m.Mode.ESTOP)
        hand.wait_for(m.JointState, lambda s: bool(s.fault_flags), timeout=2.0)
        snap = mon.snapshot()
    assert snap.mode == "ESTOP"
    assert snap.faults == ("ESTOP: emergency stop requested",)
    assert any(s.startswith("FAULT_LATCHED") for s in snap.status)


def test_errors_become_exit_codes(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    rc, _, err = run(capsys, "info", "/dev/no-such-port")
    assert rc == 1 and "error:" in err and "/dev/no-such-port" in err
    monkeypatch.setitem(sys.modules, "tilde_sdk.tools.fuzz", None)  # as if the library were not installed
    rc, _, err = run(capsys, "fuzz", "/dev/no-such-port")
    assert rc == 3 and "tilde fuzz" in err and "tilde_sdk.tools.fuzz" in err


def test_sim_prints_ports_that_answer_and_stops_on_ctrl_c(tmp_path: Path) -> None:
    registry = tmp_path / "registry"  # its own: only the simulators `tilde sim` starts
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}  # the port lines flush themselves
    env["TILDE_REGISTRY_DIR"] = str(registry)
    env["PYTHONFAULTHANDLER"] = "1"
    proc = subprocess.Popen(
        [sys.executable, "-m", "tilde_sdk.cli", "sim"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
        bufsize=0,
    )
    try:
        assert proc.stdout is not None
        ports: dict[str, str] = {}
        deadline = time.monotonic() + 20
        while len(ports) < 2 and time.monotonic() < deadline:
            if select.select([proc.stdout], [], [], 0.5)[0]:
                line = proc.stdout.readline().decode()
                assert line, f"tilde sim exited: {proc.stderr.read().decode() if proc.stderr else ''}"
                key, _, value = line.strip().partition(" ")
                ports[key] = value
        assert set(ports) == {"TELEHAND", "DELTAHAND"}, ports
        assert len(list(registry.glob("*.json"))) == 2  # both registered while running
        with Device(ports["TELEHAND"]) as tele, Device(ports["DELTAHAND"]) as hand:
            assert tele.info is not None and tele.info.board_kind == m.BoardKind.TELEHAND
            assert hand.info is not None and hand.info.board_kind == m.BoardKind.VIRTUAL_DELTAHAND
            first = tele.wait_for(m.Sliders).joint_um
            time.sleep(1.0)
            assert tele.wait_for(m.Sliders).joint_um != first  # the scripted operator moves the sliders
        proc.send_signal(signal.SIGINT)
        try:
            code = proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGABRT)  # PYTHONFAULTHANDLER: every thread's stack to stderr
            _, err = proc.communicate(timeout=20)
            pytest.fail(f"tilde sim did not stop within 20 s of Ctrl-C; its stacks:\n{err.decode()[-6000:]}")
        assert code == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert not list(registry.glob("*.json"))  # both simulators stopped and unregistered


def test_teleop_record_plot_and_dataset_on_the_virtual_rig(capsys: pytest.CaptureFixture[str], registry: Path,
                                                            tmp_path: Path) -> None:  # fmt: skip
    root = tmp_path / "demos"
    with VirtualRig() as rig:
        rig.operator.play(sine_pose(amplitude_mm=2.0))
        ports = ("--telehand", rig.telehand_port, "--deltahand", rig.deltahand_port)
        # Relayed: the direct twin's link check wants >= 50 % of 1 kHz, more than simavr gives on a loaded host.
        rc, out, err = run(capsys, "teleop", *ports, "--relay", "--seconds", "0.3")
        assert rc == 0 and "engaged (relay)" in err and "mode POSITION" in out, err
        assert re.search(r"relay: \d+ forwarded", out)
        rc, out, err = run(capsys, "record", str(root), "--task", "t", *ports, "--episodes", "1",
                           "--episode-time", "1.0", "--reset-time", "0", "--relay",
                           "--camera", "in_hand=synthetic", "--camera-size", "48x64")  # fmt: skip
        assert rc == 0, err
        assert "1 saved" in out
        rig.operator.pause()
        rc, out, err = run(capsys, "replay", str(root / "episode_000000"), "--deltahand", rig.deltahand_port, "--idle")
        assert rc == 0, err
        assert re.search(r"targets from\s*│\s*actions", out) and re.search(r"targets sent\s*│\s*[1-9]\d+", out), out
    rc, out, err = run(capsys, "plot", str(root / "episode_000000"), "--out", str(tmp_path / "plots"))
    assert rc == 0, err
    assert sorted(p.name for p in (tmp_path / "plots").iterdir()) == ["joints.png", "mapping_error.png", "rates.png"]
    mean = float(re.search(r"mean mapping error ([\d.]+) mm", out).group(1))  # type: ignore[union-attr]
    assert 0.0 < mean < 2.0  # the hand follows the sliders (0.03 mm on an idle host)
    assert re.search(r"cam_in_hand\s*│\s*\d+\s*│\s*[\d.]+", out)  # the camera's rate, among the streams
    rc, out, err = run(capsys, "dataset", "build", str(root), "--out", str(tmp_path / "d.zarr"), "--rate", "20")
    assert rc == 0, err
    steps = int(re.search(r"1 episodes, (\d+) steps", out).group(1))  # type: ignore[union-attr]
    assert 10 <= steps <= 21  # 1 s at 20 Hz


def test_plot_of_an_npz_episode(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    from tilde_sdk.tools.plot import EpisodeArrays

    t = np.linspace(0.0, 2.0, 300)
    desired = 10.0 + np.sin(t)[:, None] * np.ones(12)
    EpisodeArrays.from_arrays(t, desired, desired + 0.2, {"sliders": t}).save_npz(tmp_path / "ep.npz")
    rc, out, _ = run(capsys, "plot", str(tmp_path / "ep.npz"), "--out", str(tmp_path / "p"))
    assert rc == 0
    assert "mean mapping error 0.200 mm" in out


def test_fuzz_reports_and_its_verdict_is_the_exit_code(capsys: pytest.CaptureFixture[str], registry: Path) -> None:
    with VirtualDeltaHand() as sim:
        rc, out, _ = run(capsys, "fuzz", sim.host, "--seconds", "0.5", "--seed", "3")
    assert out.startswith("fuzz VIRTUAL_DELTAHAND") and "seed 3" in out
    assert re.search(r"rx_frames\s+\d+\s+\d+", out)  # the model-vs-board counter table
    assert rc == (0 if out.rstrip().endswith("PASS") else 1)


def test_calibrate_sweep_is_stored(
    capsys: pytest.CaptureFixture[str], registry: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from tilde_sdk.clients.calibration import CalibrationSession

    with VirtualRig(wired=False) as rig:
        rig.operator.set_joints_mm([0.0] * 12)  # parked at the 0 mm ends
        time.sleep(0.1)
        start = CalibrationSession.start

        def start_then_sweep(self: CalibrationSession, timeout: float = 1.0) -> None:
            start(self, timeout)  # the parked readings taken: now sweep every slider to 20 mm and back
            rig.operator.play(lambda t: [20.0 * min(1.0, t / 0.3) * (1.0 if t < 0.6 else 0.0)] * 12)

        monkeypatch.setattr(CalibrationSession, "start", start_then_sweep)
        rc, out, err = run(capsys, "calibrate", rig.telehand_port, "--seconds", "1.2", "--dir", str(tmp_path))
    assert rc == 0, err
    saved = list(tmp_path.glob("telehand-*.json"))
    assert len(saved) == 1 and f"stored on the board (EEPROM) and in {saved[0]}" in out.replace("\n", "")
    assert out.count(" ok ") == 12  # every slider row usable
    cal = json.loads(saved[0].read_text())["calibration"]
    assert all(lo < 100 for lo in cal["raw_min"]) and all(hi > 900 for hi in cal["raw_max"])  # 0..1023 counts
    assert not any(cal["invert"])
