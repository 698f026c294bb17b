"""`--teleop.type=tilde_telehand`: the TeleHand's settings as LeRobot's command lines give them."""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.teleoperators.config import TeleoperatorConfig


@TeleoperatorConfig.register_subclass("tilde_telehand")
@dataclass(kw_only=True)
class TildeTeleHandConfig(TeleoperatorConfig):  # type: ignore[misc]  # LeRobot is untyped here (mypy override)
    # What names the board, as tilde_sdk.open_board takes it: "telehand" (the one on USB), a port path,
    # serial:<SN>, virtual:telehand (a virtual board started with `tilde sim`).
    port: str = "telehand"
    # calibrate(): sweep the sliders for this long, or until Enter when None (tilde_sdk's calibration flow).
    calibration_s: float | None = None
    # LeRobot's own calibration_dir, when given, holds the SDK's calibration files; else the SDK's folder
    # ($TILDE_CALIBRATION_DIR or ~/.config/tilde/calibration), which `tilde calibrate` writes too.

    def __post_init__(self) -> None:
        if self.calibration_s is not None and self.calibration_s <= 0:
            raise ValueError("calibration_s must be > 0 (or None: until Enter)")
