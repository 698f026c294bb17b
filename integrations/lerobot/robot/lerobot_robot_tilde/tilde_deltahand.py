"""The DeltaHand as a LeRobot Robot, on tilde_sdk's DeltaHand client.

    observation: finger<f>_joint<j> (12 measured joints, mm; joints.py) + <camera_name> (H, W, 3) uint8
    action:      finger<f>_joint<j> (12 targets, mm)

What each LeRobot call does on the board:
- connect: opens the board (tilde_sdk.open_board), calibrates if asked and needed, configures, starts
  the camera;
- configure: POSITION mode holding the measured joints (nothing moves at the switch), or, with
  `twin`, the SDK's safe engage with the TeleHand LeRobot's teleoperator opened (a mismatch over
  `max_mismatch_mm` is refused, else the hand ramps to the sliders, then follows them);
- send_action: targets clipped to the board's limits (TARGET_MIN_UM..TARGET_MAX_UM, read from it; the
  firmware clips to them too, and its slew limit stays in force), ramped in after connect; in twin
  mode nothing is sent (the boards talk to each other) and the TeleHand's pose is returned;
- calibrate: the DeltaHand's calibration is its stored configuration (the pots' scale and offset,
  limits, gains): restores the host's copy of it when the board booted on defaults, else stores
  the configuration in force. is_calibrated: the board has a stored configuration.
- disconnect: twin stopped, then IDLE (the motors coast) or POSITION hold, the board closed.
"""

from __future__ import annotations

import logging
import time
from functools import cached_property
from typing import Any

import numpy as np
from lerobot.robots.robot import Robot
from lerobot.utils.errors import DeviceAlreadyConnectedError, DeviceNotConnectedError

from tilde_sdk.clients.deltahand import DeltaHand
from tilde_sdk.link import config_copy
from tilde_sdk.link.open_board import open_board
from tilde_sdk.protocol import messages as m
from tilde_sdk.twin import Engaged, TwinMode, engage

from . import twin_registry
from .cameras import InHandCamera, open_in_hand
from .config_tilde_deltahand import TildeDeltaHandConfig
from .joints import F64, joint_features, to_dict, to_vector

log = logging.getLogger(__name__)


class TildeDeltaHand(Robot):  # type: ignore[misc]  # LeRobot is untyped here (mypy override)
    config_class = TildeDeltaHandConfig
    # The dataset's robot_type; the same as `tilde dataset export-lerobot`'s, so the two merge.
    name = "tilde_deltahand"

    def __init__(self, config: TildeDeltaHandConfig) -> None:
        super().__init__(config)
        self.config = config
        self.hand: DeltaHand | None = None
        self.cameras: dict[str, Any] = {}  # LeRobot counts them (image writer threads)
        self._cam: InHandCamera | None = None
        self._twin: Engaged | None = None
        self._cancel_release: Any = None
        self._lo: F64 = np.zeros(12)
        self._hi: F64 = np.zeros(12)
        self._ramp_from: F64 | None = None  # last target while ramping in; None once engaged
        self._ramp_t = 0.0

    # ---- features ---------------------------------------------------------------------------
    @cached_property
    def observation_features(self) -> dict[str, Any]:
        feats: dict[str, Any] = dict(joint_features())
        if self.config.camera:
            feats[self.config.camera_name] = (self.config.camera_height, self.config.camera_width, 3)
        return feats

    @cached_property
    def action_features(self) -> dict[str, Any]:
        return dict(joint_features())

    # ---- lifecycle ----------------------------------------------------------------------------
    @property
    def is_connected(self) -> bool:
        return self.hand is not None and self.hand.connected

    @property
    def is_calibrated(self) -> bool:
        if self.hand is None:
            return False
        return not self.hand.hello().status & m.Status.CALIBRATION_DEFAULTS

    def connect(self, calibrate: bool = True) -> None:
        if self.is_connected:
            raise DeviceAlreadyConnectedError(f"{self} is already connected")
        self.hand = open_board(self.config.port, DeltaHand)
        try:
            if calibrate and not self.is_calibrated:
                self.calibrate()
            # The camera first: building the world takes seconds, which would trip the board's
            # command watchdog once POSITION mode waits for targets.
            if self.config.camera:
                self._cam = open_in_hand(
                    self.config.camera,
                    self.hand,
                    name=self.config.camera_name,
                    size=(self.config.camera_height, self.config.camera_width),
                    fps=self.config.camera_fps,
                    world_seed=self.config.world_seed,
                )
                self.cameras = {self.config.camera_name: self._cam.camera}
            self.configure()
        except BaseException:
            self._close()
            raise
        log.info("%s connected on %s (twin %s)", self, self.hand.port_name, self.config.twin)

    def calibrate(self) -> None:
        hand = self._need_hand()
        if not hand.hello().status & m.Status.CALIBRATION_DEFAULTS:
            log.info("%s: the board has a stored configuration; nothing to calibrate", self)
            return
        copy = config_copy.find_copy(hand)
        hand.idle()  # parameters change only in IDLE
        if copy is not None:
            changed = config_copy.restore_copy(hand, copy)
            log.info("%s: restored the host's copy %s (%d values changed)", self, copy.path, len(changed))
        else:
            hand.store_config()
            log.warning(
                "%s: no stored configuration and no host copy: stored the one in force (the reference "
                "hand's pot scale and limits); change it with `tilde config` if your build differs",
                self,
            )

    def configure(self) -> None:
        hand = self._need_hand()
        lim = hand.limits(refresh=True)
        self._lo, self._hi = np.asarray(lim.min_mm), np.asarray(lim.max_mm)
        if self.config.twin == "off":
            hand.position_mode(hold=True)
            self._ramp_from, self._ramp_t = np.clip(hand.positions_mm(), self._lo, self._hi), time.monotonic()
            return
        tele = twin_registry.find(self.config.twin_telehand_port)
        mode: TwinMode = "direct" if self.config.twin == "direct" else "relay"
        self._twin = engage(tele, hand, mode, max_mismatch_mm=self.config.max_mismatch_mm)
        self._cancel_release = twin_registry.on_release(tele, self._stop_twin)
        rep = self._twin.report
        log.info("%s: twin %s engaged after %.2f s (%d ramp ticks)", self, mode, rep.ramp_s, rep.ticks)

    def disconnect(self) -> None:
        if self.hand is None:
            raise DeviceNotConnectedError(f"{self} is not connected")
        try:
            self._stop_twin()
            if self.hand.connected:
                faults = self.hand.faults()
                if faults:
                    log.info("%s: latched faults at disconnect: %s", self, "; ".join(map(str, faults)))
                if self.config.disconnect_mode == "idle":
                    self.hand.idle()
                else:
                    self.hand.position_mode(hold=True)
        finally:
            self._close()

    # ---- the loop -----------------------------------------------------------------------------
    def get_observation(self) -> dict[str, Any]:
        hand = self._need_hand()
        obs: dict[str, Any] = to_dict(hand.positions_mm())
        if self._cam is not None:
            if self._cam.follower is not None and self._cam.follower.error is not None:
                raise RuntimeError(f"the world camera's world stopped: {self._cam.follower.error!r}")
            frame = self._cam.camera.latest()
            if frame is None:
                frame = self._cam.camera.wait_first(1.0)
            obs[self.config.camera_name] = np.array(frame.image)  # frames are shared read-only
        return obs

    def send_action(self, action: dict[str, Any]) -> dict[str, Any]:
        hand = self._need_hand()
        goal = np.clip(to_vector(action), self._lo, self._hi)
        if self._twin is not None:
            return to_dict(goal)  # the boards follow each other; the host sends nothing
        if self.config.max_relative_target is not None:
            now = hand.positions_mm()
            step = self.config.max_relative_target
            goal = np.clip(goal, now - step, now + step)
        goal = self._ramp(goal)
        hand.set_targets(goal, clip=True)
        return to_dict(goal)

    # ---- helpers ------------------------------------------------------------------------------
    def _ramp(self, goal: F64) -> F64:
        """Bounded steps toward `goal` until the first time it is reached, then `goal` as is."""
        if self._ramp_from is None:
            return goal
        now = time.monotonic()
        # At most 0.1 s of travel per call: a first action long after connect still ramps.
        dt = min(now - self._ramp_t, 0.1)
        lim = self.config.engage_speed_mm_s * dt
        cur: F64 = self._ramp_from + np.clip(goal - self._ramp_from, -lim, lim)
        self._ramp_t = now
        if np.max(np.abs(goal - cur)) < 1e-6:
            self._ramp_from = None
        else:
            self._ramp_from = cur
        return cur

    def _stop_twin(self) -> None:
        """Twin off while both boards answer: the hand holds where it is, the TeleHand stops forwarding."""
        twin, self._twin = self._twin, None
        if self._cancel_release is not None:
            self._cancel_release()
            self._cancel_release = None
        if twin is not None:
            try:
                twin.stop()
            except Exception as exc:  # a board already gone: the DeltaHand's watchdog holds it
                log.warning("%s: stopping twin mode: %s", self, exc)

    def _need_hand(self) -> DeltaHand:
        if self.hand is None or not self.hand.connected:
            raise DeviceNotConnectedError(f"{self} is not connected. Run `.connect()` first.")
        return self.hand

    def _close(self) -> None:
        if self._cam is not None:
            self._cam.close()
            self._cam = None
        self.cameras = {}
        if self.hand is not None:
            self.hand.close()
            self.hand = None
