"""tilde_sdk: script the DeltaHand and TeleHand over the Tilde protocol.

    from tilde_sdk import DeltaHand, TeleHand, engage

    with TeleHand("virtual:telehand") as tele, DeltaHand("virtual:deltahand") as hand:
        with engage(tele, hand, "direct"):      # safe engage, then the boards talk directly
            print(hand.fingertips())            # (4, 3) mm, by FK of the measured joints

Recording (`tilde_sdk.recorder`), cameras (`tilde_sdk.camera`), datasets
(`tilde_sdk.dataset`, the `dataset` extra) and the virtual rig (`tilde_sdk.sim`)
are imported from their modules.
"""

from .clients.deltahand import DeltaHand, FaultReport, Gains, Limits, WrongBoardError
from .clients.telehand import Calibration, TeleHand
from .errors import DeviceTimeoutError, DisconnectedError, NackError, ProtocolMismatchError, TildeError
from .hand.geometry import HandGeometry
from .hand.kinematics import HandKinematics, UnreachableError
from .link.device import Device
from .link.discovery import find_boards
from .link.open_board import open_board
from .twin import EngageRefused, Handover, Relay, engage

__version__ = "0.1.0"

__all__ = [
    "Calibration",
    "DeltaHand",
    "Device",
    "DeviceTimeoutError",
    "DisconnectedError",
    "EngageRefused",
    "FaultReport",
    "Gains",
    "HandGeometry",
    "HandKinematics",
    "Handover",
    "Limits",
    "NackError",
    "ProtocolMismatchError",
    "Relay",
    "TeleHand",
    "TildeError",
    "UnreachableError",
    "WrongBoardError",
    "engage",
    "find_boards",
    "open_board",
]
