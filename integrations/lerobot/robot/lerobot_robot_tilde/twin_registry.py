"""The TeleHands connected in this process, so the robot can engage twin mode with the one LeRobot's
teleoperator opened (LeRobot builds the robot and the teleoperator apart and hands neither the other).

lerobot_teleoperator_tilde registers its TeleHand on connect and releases it on disconnect; the robot
asks for it when it engages, and is told before the TeleHand closes (lerobot-teleoperate disconnects
the teleoperator first), so it can stop twin mode while both boards still answer.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

from tilde_sdk.clients.telehand import TeleHand

_lock = threading.Lock()
_telehands: dict[int, TeleHand] = {}
_on_release: dict[int, list[Callable[[], None]]] = {}


def register(tele: TeleHand) -> None:
    with _lock:
        _telehands[id(tele)] = tele


def release(tele: TeleHand) -> None:
    """Runs what the robot asked to run (stopping twin mode), then forgets the TeleHand."""
    with _lock:
        callbacks = _on_release.pop(id(tele), [])
        _telehands.pop(id(tele), None)
    for cb in callbacks:
        cb()


def on_release(tele: TeleHand, callback: Callable[[], None]) -> Callable[[], None]:
    """Calls `callback` when `tele` is released; returns a function that cancels it."""
    with _lock:
        _on_release.setdefault(id(tele), []).append(callback)

    def cancel() -> None:
        with _lock:
            cbs = _on_release.get(id(tele), [])
            if callback in cbs:
                cbs.remove(callback)

    return cancel


def find(port: str | None = None) -> TeleHand:
    """The connected TeleHand (the one on `port` when given). LookupError when there is none, or
    more than one and no port names it."""
    with _lock:
        found = [t for t in _telehands.values() if port is None or port in (t.port_name, t.url)]
    if len(found) == 1:
        return found[0]
    if not found:
        raise LookupError(
            "twin mode needs the TeleHand connected in this process as LeRobot's teleoperator "
            "(--teleop.type=tilde_telehand), connected before the robot (lerobot-record and lerobot-teleoperate "
            "connect the teleoperator first)" + (f"; none is on {port}" if port else "")
        )
    raise LookupError(f"{len(found)} TeleHands are connected; name one with --robot.twin_telehand_port")
