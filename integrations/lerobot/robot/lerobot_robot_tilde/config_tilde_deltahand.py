"""`--robot.type=tilde_deltahand`: the DeltaHand's settings as LeRobot's command lines give them."""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.robots.config import RobotConfig

TWIN_MODES = ("off", "direct", "relay")
DISCONNECT_MODES = ("idle", "hold")


@RobotConfig.register_subclass("tilde_deltahand")
@dataclass(kw_only=True)
class TildeDeltaHandConfig(RobotConfig):  # type: ignore[misc]  # LeRobot is untyped here (mypy override)
    # What names the board, as tilde_sdk.open_board takes it: "deltahand" (the one on USB), a port path,
    # serial:<SN>, virtual:deltahand (a virtual board started with `tilde sim`).
    port: str = "deltahand"
    # The in-hand camera (lerobot_robot_tilde.cameras): None, world[:<task>], fingertips, or any
    # tilde_sdk.camera.open_camera spec (an http:// stream, /dev/video0, a file, synthetic).
    camera: str | None = None
    camera_name: str = "in_hand"  # the feature is observation.images.<camera_name>
    camera_height: int = 240
    camera_width: int = 320
    camera_fps: float = 30.0
    world_seed: int | None = 0  # the world camera's scene (block pose, goal) at connect
    # Twin mode: "direct" (the TeleHand's UART drives the DeltaHand, the host only records), "relay"
    # (the SDK forwards at >= 500 Hz on its own thread), "off" (LeRobot's loop sends every action).
    # direct and relay need --teleop.type=tilde_telehand and go through the SDK's safe engage.
    twin: str = "off"
    twin_telehand_port: str | None = None  # which TeleHand, when several are connected
    max_mismatch_mm: float = 4.0  # the SDK's engage refuses a larger TeleHand-to-hand mismatch
    # With twin off, the first actions after connect are ramped to at this speed (the SDK engage's
    # 0.25 mm per 10 ms), so a far first action does not jump the hand at the board's slew limit.
    engage_speed_mm_s: float = 25.0
    # LeRobot's max_relative_target: the largest step from the measured joints per action (mm), or None.
    max_relative_target: float | None = None
    disconnect_mode: str = "idle"  # idle: the motors coast; hold: POSITION at the measured joints

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.twin not in TWIN_MODES:
            raise ValueError(f"twin must be one of {TWIN_MODES}, got {self.twin!r}")
        if self.disconnect_mode not in DISCONNECT_MODES:
            raise ValueError(f"disconnect_mode must be one of {DISCONNECT_MODES}, got {self.disconnect_mode!r}")
        if self.camera_height <= 0 or self.camera_width <= 0 or self.camera_fps <= 0:
            raise ValueError("camera_height, camera_width and camera_fps must be > 0")
        if self.engage_speed_mm_s <= 0 or self.max_mismatch_mm <= 0:
            raise ValueError("engage_speed_mm_s and max_mismatch_mm must be > 0")
        if self.max_relative_target is not None and self.max_relative_target <= 0:
            raise ValueError("max_relative_target must be > 0 (or None)")
