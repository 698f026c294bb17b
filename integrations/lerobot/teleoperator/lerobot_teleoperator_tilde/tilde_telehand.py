"""The TeleHand as a LeRobot Teleoperator, on tilde_sdk's TeleHand client.

    action: finger<f>_joint<j> (12 calibrated slider positions, mm, in the DeltaHand's joint order:
            the board maps slider s to joint CAL_JOINT_MAP[s]); the robot's action names exactly

- connect: opens the board, calibrates if asked and needed, and makes the TeleHand known to the
  robot in this process (twin_registry), for `--robot.twin=direct`;
- calibrate: the SDK's TeleHand calibration: the saved file for this board (by uid) written back,
  else the live sweep (park every slider at 0 mm, move each end to end; Enter or `calibration_s`),
  stored in the board's EEPROM and the file. is_calibrated: the board booted on a stored calibration;
- get_action: the latest SLIDERS frame's calibrated positions; no feedback (the sliders are passive).
"""

from __future__ import annotations

import logging
import select
import sys
import time
from functools import cached_property
from pathlib import Path
from typing import Any

from lerobot.teleoperators.teleoperator import Teleoperator
from lerobot.utils.errors import DeviceAlreadyConnectedError, DeviceNotConnectedError

from lerobot_robot_tilde import twin_registry
from lerobot_robot_tilde.joints import joint_features, to_dict
from tilde_sdk.clients import calibration as cal
from tilde_sdk.clients.telehand import TeleHand
from tilde_sdk.link.open_board import open_board
from tilde_sdk.protocol import messages as m

from .config_tilde_telehand import TildeTeleHandConfig

log = logging.getLogger(__name__)


class TildeTeleHand(Teleoperator):  # type: ignore[misc]  # LeRobot is untyped here (mypy override)
    config_class = TildeTeleHandConfig
    name = "tilde_telehand"

    def __init__(self, config: TildeTeleHandConfig) -> None:
        super().__init__(config)
        self.config = config
        self.tele: TeleHand | None = None

    @cached_property
    def action_features(self) -> dict[str, Any]:
        return dict(joint_features())

    @cached_property
    def feedback_features(self) -> dict[str, Any]:
        return {}

    @property
    def is_connected(self) -> bool:
        return self.tele is not None and self.tele.connected

    @property
    def is_calibrated(self) -> bool:
        if self.tele is None:
            return False
        return not self.tele.hello().status & m.Status.CALIBRATION_DEFAULTS

    def connect(self, calibrate: bool = True) -> None:
        if self.is_connected:
            raise DeviceAlreadyConnectedError(f"{self} is already connected")
        self.tele = open_board(self.config.port, TeleHand)
        try:
            if calibrate and not self.is_calibrated:
                self.calibrate()
            self.configure()
        except BaseException:
            self.tele.close()
            self.tele = None
            raise
        twin_registry.register(self.tele)
        log.info("%s connected on %s", self, self.tele.port_name)

    def configure(self) -> None:
        self._need_tele().sliders(timeout=2.0)  # the slider stream runs

    def calibrate(self) -> None:
        tele = self._need_tele()
        folder = self._calibration_folder()
        uid = cal.uid_hex(tele.info if tele.info is not None else tele.hello())
        saved = cal.calibration_path(uid, folder)
        if saved.is_file():
            cal.restore(tele, folder)
            log.info("%s: restored the saved calibration %s", self, saved)
            return
        if self.config.calibration_s is None and not sys.stdin.isatty():
            raise RuntimeError(
                f"{self}: the TeleHand has no stored calibration and none is saved in {saved.parent}; calibrate "
                f"it in a terminal (lerobot-calibrate --teleop.type=tilde_telehand --teleop.port={self.config.port}, "
                f"or `tilde calibrate {self.config.port}`), or give --teleop.calibration_s"
            )
        if self.config.calibration_s is None:
            input("Park every slider at its 0 mm end, then press Enter to start the sweep ")
        with cal.CalibrationSession(tele) as session:
            print(
                "Move every slider from end to end"
                + ("; press Enter when done" if not self.config.calibration_s else "")
            )
            end = time.monotonic() + self.config.calibration_s if self.config.calibration_s else None
            while (end is None and not _enter_pressed()) or (end is not None and time.monotonic() < end):
                session.update()
                time.sleep(0.05)
            path = session.save(folder)
        log.info("%s: calibration stored on the board and in %s", self, path)

    def get_action(self) -> dict[str, Any]:
        return to_dict(self._need_tele().joints_mm())

    def send_feedback(self, feedback: dict[str, Any]) -> None:
        pass  # passive sliders: nothing to drive

    def disconnect(self) -> None:
        if self.tele is None:
            raise DeviceNotConnectedError(f"{self} is not connected")
        try:
            twin_registry.release(self.tele)  # the robot stops twin mode while the TeleHand still answers
        finally:
            self.tele.close()
            self.tele = None

    def _calibration_folder(self) -> Path | None:
        return Path(self.config.calibration_dir) if self.config.calibration_dir else None

    def _need_tele(self) -> TeleHand:
        if self.tele is None or not self.tele.connected:
            raise DeviceNotConnectedError(f"{self} is not connected. Run `.connect()` first.")
        return self.tele


def _enter_pressed() -> bool:
    ready, _, _ = select.select([sys.stdin], [], [], 0)
    return bool(ready) and sys.stdin.readline() is not None
