"""The Robot and Teleoperator plugins, found the way LeRobot finds plugins, on the virtual boards.

Positions are checked against the virtual DeltaHand's simulator (its plants' true positions, by its
control channel), so a joint sent to the wrong actuator, a renamed key or a lost action fails here.
"""

from __future__ import annotations

import json
import os
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from lerobot.envs.configs import EnvConfig
from lerobot.robots import RobotConfig, make_robot_from_config
from lerobot.teleoperators import TeleoperatorConfig, make_teleoperator_from_config
from lerobot.utils.import_utils import register_third_party_plugins
from plugin_support import hand_joints_mm, pose

from lerobot_robot_tilde import JOINT_NAMES, TildeDeltaHand
from lerobot_teleoperator_tilde import TildeTeleHand
from tilde_sdk.clients import calibration as cal
from tilde_sdk.clients.telehand import Calibration, TeleHand
from tilde_sdk.sim.rig import VirtualRig
from tilde_sdk.twin import EngageRefused

pytest_plugins = ["plugin_support"]  # the shared fixtures (private_env, rig)

REPO = Path(__file__).resolve().parents[3]
TILDE_PY = Path(os.environ.get("TILDE_PY", str(REPO / ".venv" / "bin" / "python")))


def make_robot(rig: VirtualRig, **kw: Any) -> TildeDeltaHand:
    cfg = RobotConfig.get_choice_class("tilde_deltahand")(port=rig.deltahand_port, **kw)
    robot = make_robot_from_config(cfg)
    assert isinstance(robot, TildeDeltaHand)
    return robot


def make_teleop(rig: VirtualRig, **kw: Any) -> TildeTeleHand:
    cfg = TeleoperatorConfig.get_choice_class("tilde_telehand")(port=rig.telehand_port, **kw)
    teleop = make_teleoperator_from_config(cfg)
    assert isinstance(teleop, TildeTeleHand)
    return teleop


def settle(rig: VirtualRig, want: list[float], tol_mm: float = 0.4, timeout_s: float = 4.0) -> np.ndarray:
    """The plants' joints once every one is within tol of `want` (or at the timeout)."""
    end = time.monotonic() + timeout_s
    while True:
        got = hand_joints_mm(rig)
        if np.max(np.abs(got - want)) < tol_mm or time.monotonic() > end:
            return got
        time.sleep(0.05)


@pytest.fixture(scope="module")
def plugins(private_env: Path) -> None:
    register_third_party_plugins()


@pytest.fixture
def teleop(rig: VirtualRig, plugins: None) -> Iterator[TildeTeleHand]:
    t = make_teleop(rig)
    t.connect()
    yield t
    if t.is_connected:
        t.disconnect()


def test_discovered_as_lerobot_plugins(plugins: None) -> None:
    # Registered by the import LeRobot's discovery did (distribution name = module name).
    assert RobotConfig.get_choice_class("tilde_deltahand").__module__.startswith("lerobot_robot_tilde")
    assert TeleoperatorConfig.get_choice_class("tilde_telehand").__module__.startswith("lerobot_teleoperator_tilde")
    assert EnvConfig.get_choice_class("tilde").__module__.startswith("lerobot_env_tilde")


def test_features_name_the_joints_in_firmware_order(plugins: None) -> None:
    robot = make_robot_from_config(RobotConfig.get_choice_class("tilde_deltahand")(camera="synthetic"))
    assert list(robot.action_features) == list(JOINT_NAMES)
    assert list(robot.observation_features) == [*JOINT_NAMES, "in_hand"]
    assert robot.observation_features["in_hand"] == (240, 320, 3)
    teleop = make_teleoperator_from_config(TeleoperatorConfig.get_choice_class("tilde_telehand")())
    assert list(teleop.action_features) == list(robot.action_features)
    assert JOINT_NAMES[:4] == ("finger0_joint0", "finger0_joint1", "finger0_joint2", "finger1_joint0")


def test_joint_names_are_the_tilde_exports() -> None:
    """lerobot-record's datasets and `tilde dataset export-lerobot`'s must share names to merge."""
    code = "import json; from tilde_sdk.dataset.lerobot import JOINT_NAMES; print(json.dumps(JOINT_NAMES))"
    env = {**os.environ, "PYTHONPATH": str(REPO / "sdk")}
    out = subprocess.run([str(TILDE_PY), "-c", code], check=True, capture_output=True, text=True, env=env).stdout
    assert tuple(json.loads(out)) == JOINT_NAMES


def test_robot_drives_the_virtual_deltahand(rig: VirtualRig, plugins: None) -> None:
    robot = make_robot(rig, camera="fingertips", camera_height=48, camera_width=64)
    assert (robot.is_connected, robot.is_calibrated) == (False, False)
    robot.connect()
    try:
        assert (robot.is_connected, robot.is_calibrated) == (True, True)  # calibrate() stored the configuration
        obs = robot.get_observation()
        assert set(obs) == set(robot.observation_features)
        assert obs["in_hand"].shape == (48, 64, 3) and obs["in_hand"].dtype == np.uint8
        start = np.array([obs[n] for n in JOINT_NAMES])
        np.testing.assert_allclose(start, hand_joints_mm(rig), atol=0.3)
        want = pose(9.0, 2.0)
        # Ramped in after connect: one call moves at most engage_speed x 0.1 s.
        first = robot.send_action(dict(zip(JOINT_NAMES, want, strict=True)))
        assert max(abs(first[n] - s) for n, s in zip(JOINT_NAMES, start, strict=True)) <= 2.5 + 1e-6
        for _ in range(60):
            sent = robot.send_action(dict(zip(JOINT_NAMES, want, strict=True)))
            time.sleep(0.03)
        assert [sent[n] for n in JOINT_NAMES] == pytest.approx(want)
        got = settle(rig, want)
        np.testing.assert_allclose(got, want, atol=0.4)
        obs = robot.get_observation()
        np.testing.assert_allclose([obs[n] for n in JOINT_NAMES], want, atol=0.4)
        # Beyond the board's limits (1..19 mm): clipped, and the returned action says so.
        out = robot.send_action({**dict(zip(JOINT_NAMES, want, strict=True)), "finger2_joint1": 25.0})
        assert out["finger2_joint1"] == pytest.approx(19.0)
        with pytest.raises(KeyError, match="finger3_joint2"):
            robot.send_action(dict(zip(JOINT_NAMES[:-1], want, strict=False)))
    finally:
        robot.disconnect()
    assert not robot.is_connected
    assert rig.deltahand_sim.stats().app_mode.upper() == "IDLE"


def test_teleop_reads_the_calibrated_sliders(rig: VirtualRig, teleop: TildeTeleHand) -> None:
    assert teleop.is_calibrated
    want = pose(8.0, 3.0)
    rig.operator.set_joints_mm(want)
    time.sleep(0.3)
    act = teleop.get_action()
    assert list(act) == list(JOINT_NAMES)
    np.testing.assert_allclose([act[n] for n in JOINT_NAMES], want, atol=0.1)


def test_teleop_calibrate_restores_the_saved_calibration(rig: VirtualRig, plugins: None) -> None:
    with TeleHand(rig.telehand_port) as tele:
        uid = cal.uid_hex(tele.hello())
    teleop = make_teleop(rig)
    path = cal.calibration_path(uid)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"calibration": Calibration.defaults().to_dict()}))
    try:
        teleop.connect(calibrate=False)
        teleop.calibrate()
        assert teleop.is_calibrated
    finally:
        path.unlink()
        teleop.disconnect()
    # Without a file and without a terminal, it says what to run instead of waiting for Enter.
    teleop.connect(calibrate=False)
    try:
        with pytest.raises(RuntimeError, match=r"lerobot-calibrate --teleop\.type=tilde_telehand"):
            teleop.calibrate()
    finally:
        teleop.disconnect()


def test_direct_twin_the_boards_follow_each_other(rig: VirtualRig, teleop: TildeTeleHand) -> None:
    start = hand_joints_mm(rig)
    rig.operator.set_joints_mm(list(start + 1.0))  # within the 4 mm engage check
    time.sleep(0.2)
    robot = make_robot(rig, twin="direct")
    robot.connect()
    try:
        want = pose(10.0, 2.5)
        rig.operator.set_joints_mm(want)
        # No send_action at all: the DeltaHand follows the TeleHand's UART, not the host.
        got = settle(rig, want, timeout_s=5.0)
        np.testing.assert_allclose(got, want, atol=0.4)
        sent = robot.send_action(teleop.get_action())  # what LeRobot's loop records
        np.testing.assert_allclose([sent[n] for n in JOINT_NAMES], want, atol=0.1)
    finally:
        teleop.disconnect()  # first, as lerobot-teleoperate does: the robot stops twin while both answer
        robot.disconnect()
    assert rig.deltahand_sim.stats().app_mode.upper() == "IDLE"


def test_direct_twin_refuses_a_large_mismatch(rig: VirtualRig, teleop: TildeTeleHand) -> None:
    start = hand_joints_mm(rig)
    far = list(np.clip(start + 6.0, 0.0, 20.0))
    rig.operator.set_joints_mm(far)
    time.sleep(0.2)
    robot = make_robot(rig, twin="direct")
    with pytest.raises(EngageRefused):
        robot.connect()
    assert not robot.is_connected
    np.testing.assert_allclose(hand_joints_mm(rig), start, atol=0.3)  # nothing moved
