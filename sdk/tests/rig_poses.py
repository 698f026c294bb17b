"""Waiting for the virtual rig's boards to reach a pose: shared by the twin, engage,
handover and client tests."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from tilde_sdk.clients.deltahand import DeltaHand
from tilde_sdk.clients.telehand import TeleHand
from tilde_sdk.protocol import messages as m
from tilde_sdk.sim.rig import VirtualRig

Boards = tuple[VirtualRig, TeleHand, DeltaHand]


def tele_at(tele: TeleHand, pose_mm: list[float], tol_mm: float = 0.1) -> None:
    """Waits until the TeleHand reports `pose_mm` (simavr runs slower on a loaded host)."""

    def there(s: m.Sliders) -> bool:
        return max(abs(u / 1000 - v) for u, v in zip(s.joint_um, pose_mm, strict=True)) < tol_mm

    tele.wait_for(m.Sliders, there, timeout=5.0)


def hand_at(hand: DeltaHand, pose_mm: list[float], tol_mm: float = 0.3, timeout: float = 3.0) -> m.JointState:
    """Waits until the DeltaHand's measured joints are at `pose_mm`."""

    def there(s: m.JointState) -> bool:
        return max(abs(p / 1000 - v) for p, v in zip(s.position_um, pose_mm, strict=True)) < tol_mm

    return hand.wait_for(m.JointState, there, timeout=timeout)


@contextlib.contextmanager
def rig_boards(wired: bool, operator_mm: list[float], *, wait: bool = True) -> Iterator[Boards]:
    """A virtual rig with both clients open and the operator holding `operator_mm`; with
    `wait`, until the TeleHand reports it."""
    with (
        VirtualRig(wired=wired) as rig,
        TeleHand(rig.telehand_port, timeout=2.0) as tele,
        DeltaHand(rig.deltahand_port, timeout=2.0) as hand,
    ):
        rig.operator.set_joints_mm(operator_mm)
        if wait:
            tele_at(tele, operator_mm)
        yield rig, tele, hand
