"""The DeltaHand client: targets in mm, modes, gains, limits, faults and fingertips.

A thin, typed layer on Device. Joint order is the firmware's actuator order:
finger f owns joints 3f, 3f+1, 3f+2. Units at this API are mm (and mm/s); the wire
carries µm, and the conversion happens here only.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from ..errors import FAULT_REASONS, TildeError, fault_detail_text
from ..hand.limits import STROKE_MM
from ..link.device import Device
from ..link.subscriptions import Received
from ..protocol import messages as m

if TYPE_CHECKING:
    from ..hand.kinematics import HandKinematics

N_FINGERS = 4
JOINTS_PER_FINGER = 3
N_JOINTS = m.N_JOINTS
DELTAHAND_KINDS = (m.BoardKind.DELTAHAND, m.BoardKind.VIRTUAL_DELTAHAND)


class WrongBoardError(TildeError):
    """The port answered, but with another kind of board."""


@dataclass(frozen=True)
class FaultReport:
    """One latched fault, readable."""

    code: m.FaultCode
    joint: int | None = None
    detail: int = 0
    mcu_time_us: int = 0

    @property
    def reason(self) -> str:
        return FAULT_REASONS.get(self.code, self.code.name.lower())

    def __str__(self) -> str:
        where = ""
        if self.joint is not None:
            where = f" on joint {self.joint} (finger {self.joint // 3}, actuator {self.joint % 3})"
        said = fault_detail_text(self.code, self.detail)
        return f"{self.code.name}{where}: {self.reason}" + (f" [{said}]" if said else "")


@dataclass(frozen=True)
class Gains:
    """Per-joint PID gains in the firmware's units (see the schema's KP/KI/KD/KFF docs)."""

    kp: tuple[int, ...]
    ki: tuple[int, ...]
    kd: tuple[int, ...]
    kff: tuple[int, ...]


@dataclass(frozen=True)
class Limits:
    """Per-joint target limits (mm) and the slew limit (mm/s)."""

    min_mm: tuple[float, ...]
    max_mm: tuple[float, ...]
    slew_mm_s: float


def as_joint_vector(values: npt.ArrayLike, what: str = "targets") -> npt.NDArray[np.float64]:
    """12 values from a (4,3) array (finger, actuator) or a flat 12; ValueError otherwise."""
    a = np.asarray(values, dtype=np.float64)
    if a.shape == (N_FINGERS, JOINTS_PER_FINGER):
        a = a.reshape(N_JOINTS)
    if a.shape != (N_JOINTS,):
        raise ValueError(f"{what}: expected shape (4, 3) or (12,), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{what}: not finite at joints {np.flatnonzero(~np.isfinite(a)).tolist()}")
    return a


class DeltaHand(Device):
    """The DeltaHand on one port. `with DeltaHand(port) as hand: hand.set_targets(...)`."""

    def __init__(self, port: Any, *, kinematics: HandKinematics | None = None, **kwargs: Any) -> None:
        super().__init__(port, **kwargs)
        if self.info is not None and self.info.board_kind not in DELTAHAND_KINDS:
            kind = m.BoardKind(self.info.board_kind).name
            self.close()
            raise WrongBoardError(f"{self.port_name} is a {kind}, not a DeltaHand")
        self._kin = kinematics
        self._limits: Limits | None = None
        self._fault_msgs: dict[int, m.Fault] = {}
        self.subscribe(m.Fault, self._on_fault)

    def _on_fault(self, rec: Received) -> None:
        if isinstance(rec.message, m.Fault):
            self._fault_msgs[rec.message.fault] = rec.message

    # ---- kinematics --------------------------------------------------------------
    @property
    def kinematics(self) -> HandKinematics:
        if self._kin is None:
            from ..hand.kinematics import HandKinematics

            self._kin = HandKinematics()
        return self._kin

    # ---- state ---------------------------------------------------------------------
    def joint_state(self, timeout: float = 1.0) -> m.JointState:
        """The latest JOINT_STATE, waiting for the first one if none has arrived."""
        st = self.latest(m.JointState)
        return st if st is not None else self.wait_for(m.JointState, timeout=timeout)

    def positions_mm(self, timeout: float = 1.0) -> npt.NDArray[np.float64]:
        return np.asarray(self.joint_state(timeout).position_um, dtype=np.float64) / 1000.0

    def fingertips(self, timeout: float = 1.0) -> npt.NDArray[np.float64]:
        """Fingertip positions (4,3) in mm in the hand frame, by FK of the measured joints."""
        return self.kinematics.fk(self.positions_mm(timeout))

    # ---- targets -------------------------------------------------------------------
    def limits(self, refresh: bool = False) -> Limits:
        if self._limits is None or refresh:
            lo = tuple(self.get_param("TARGET_MIN_UM", j) / 1000.0 for j in range(N_JOINTS))
            hi = tuple(self.get_param("TARGET_MAX_UM", j) / 1000.0 for j in range(N_JOINTS))
            self._limits = Limits(lo, hi, self.get_param("SLEW_UM_PER_S") / 1000.0)
        return self._limits

    def set_limits(
        self,
        min_mm: float | Sequence[float] | None = None,
        max_mm: float | Sequence[float] | None = None,
        slew_mm_s: float | None = None,
    ) -> Limits:
        for name, v in (("TARGET_MIN_UM", min_mm), ("TARGET_MAX_UM", max_mm)):
            if v is None:
                continue
            vals = [float(v)] * N_JOINTS if isinstance(v, (int, float)) else list(v)
            if len(vals) != N_JOINTS:
                raise ValueError(f"{name}: expected 1 or 12 values, got {len(vals)}")
            for j, x in enumerate(vals):
                self.set_param(name, round(x * 1000), j)
        if slew_mm_s is not None:
            self.set_param("SLEW_UM_PER_S", round(slew_mm_s * 1000))
        return self.limits(refresh=True)

    def set_targets(self, targets_mm: npt.ArrayLike, *, clip: bool = False) -> tuple[int, ...]:
        """Sends 12 targets in mm, as (4,3) or (12,). Outside the stroke is a ValueError; outside
        the board's limits too, unless `clip`. Returns the µm values sent."""
        t = as_joint_vector(targets_mm)
        bad = np.flatnonzero((t < 0.0) | (t > STROKE_MM))
        if bad.size:
            raise ValueError(
                f"targets outside the 0..{STROKE_MM:g} mm stroke at joints {bad.tolist()}: {t[bad].tolist()}"
            )
        lim = self.limits()
        lo, hi = np.asarray(lim.min_mm), np.asarray(lim.max_mm)
        if clip:
            t = np.clip(t, lo, hi)
        else:
            bad = np.flatnonzero((t < lo) | (t > hi))
            if bad.size:
                raise ValueError(
                    f"targets outside the board's limits at joints {bad.tolist()}: {t[bad].tolist()} mm "
                    f"(limits {lo[bad].tolist()}..{hi[bad].tolist()}); pass clip=True to clamp"
                )
        um = tuple(round(float(x) * 1000.0) for x in t)
        self.send(m.SetTargets(um))
        return um

    def move_fingertips(self, tips_mm: npt.ArrayLike, *, clip: bool = False) -> tuple[int, ...]:
        """IK of (4,3) fingertip positions, then set_targets. Raises kinematics.UnreachableError."""
        return self.set_targets(self.kinematics.ik(np.asarray(tips_mm, dtype=np.float64)), clip=clip)

    # ---- modes ---------------------------------------------------------------------
    def mode(self, timeout: float = 1.0) -> m.Mode:
        """The mode in the next JOINT_STATE: the cached one may predate a SET_MODE just acknowledged."""
        return m.Mode(self.wait_for(m.JointState, timeout=timeout).mode)

    def enter_mode(self, mode: m.Mode) -> None:
        """SET_MODE; the Device retries while the board answers BUSY (it does for a few ms
        after boot, until its first control cycle has read the joints)."""
        self.set_mode(mode)

    def position_mode(self, hold: bool = True) -> None:
        """POSITION mode. With `hold`, the targets are first set to the measured positions so
        nothing moves at the switch."""
        if hold:
            self.set_targets(self.positions_mm(), clip=True)
        self.enter_mode(m.Mode.POSITION)

    def idle(self) -> None:
        self.enter_mode(m.Mode.IDLE)

    def estop(self) -> None:
        self.set_mode(m.Mode.ESTOP)

    def twin_mode(self) -> None:
        self.enter_mode(m.Mode.TWIN)

    # ---- gains ---------------------------------------------------------------------
    def gains(self) -> Gains:
        def per_joint(name: str) -> tuple[int, ...]:
            return tuple(self.get_param(name, j) for j in range(N_JOINTS))

        return Gains(per_joint("KP"), per_joint("KI"), per_joint("KD"), per_joint("KFF"))

    def set_gains(
        self,
        kp: int | None = None,
        ki: int | None = None,
        kd: int | None = None,
        kff: int | None = None,
        joints: Sequence[int] | None = None,
    ) -> Gains:
        """Sets the given gains on `joints` (all by default); returns the gains in force."""
        js = range(N_JOINTS) if joints is None else joints
        for name, v in (("KP", kp), ("KI", ki), ("KD", kd), ("KFF", kff)):
            if v is not None:
                for j in js:
                    self.set_param(name, v, j)
        return self.gains()

    # ---- faults --------------------------------------------------------------------
    def faults(self) -> list[FaultReport]:
        """Latched faults, each with a readable reason. The joint and detail come from the
        latest FAULT message of that code, when one was seen."""
        st = self.joint_state()
        out = []
        for code in m.FaultCode:
            if code == m.FaultCode.NONE or not st.fault_flags & (1 << int(code)):
                continue
            last = self._fault_msgs.get(int(code))
            if last is not None:
                joint = None if last.joint == 255 else last.joint
                out.append(FaultReport(code, joint, last.detail, last.mcu_time_us))
            else:
                out.append(FaultReport(code))
        return out
