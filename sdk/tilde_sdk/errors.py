"""Precise exceptions of the SDK. Catch TildeError for all of them."""

from __future__ import annotations

from collections.abc import Sequence

import serial

from .protocol.handshake import ProtocolMismatchError
from .protocol.messages import Error, Fault, FaultCode


class TildeError(Exception):
    """Base of every SDK error."""


class DeviceTimeoutError(TildeError, TimeoutError):
    """A request got no answer in time (after all retries)."""

    def __init__(self, what: str, timeout: float, attempts: int) -> None:
        super().__init__(f"no answer to {what} within {timeout:.3f} s ({attempts} attempt(s))")
        self.what = what
        self.timeout = timeout
        self.attempts = attempts


class WriteTimeoutError(DeviceTimeoutError):
    """A write did not complete in time: the port is there, but the board (or the program
    behind a pty) is not reading. The link stays up; part of the frame may have gone out
    (the board's decoder then rejects it with the next one)."""

    def __init__(self, port: str, nbytes: int, timeout: float) -> None:
        TimeoutError.__init__(
            self, f"{port}: writing {nbytes} bytes took over {timeout:.3f} s (the board is not reading)"
        )
        self.what = f"write to {port}"
        self.timeout = timeout
        self.attempts = 1


class NackError(TildeError):
    """The board refused a request; `error` says why, `detail` names the limit or field.

    `attempts` counts the sends: more than one when the board answered BUSY and the
    request was retried (Device retries BUSY for up to `busy_timeout` seconds)."""

    def __init__(self, request: str, error: int, detail: int, attempts: int = 1) -> None:
        try:
            name = Error(error).name
        except ValueError:
            name = f"error {error}"
        tail = f" after {attempts} attempts" if attempts > 1 else ""
        super().__init__(f"{request} refused: {name} (detail {detail}){tail}")
        self.request = request
        self.error = error
        self.detail = detail
        self.attempts = attempts

    @property
    def code(self) -> Error | int:
        try:
            return Error(self.error)
        except ValueError:
            return self.error

    @property
    def busy(self) -> bool:
        """The board said BUSY: the same request may succeed a little later."""
        return self.error == int(Error.BUSY)


class DisconnectedError(TildeError, ConnectionError):
    """The port went away (unplugged board, closed pty, killed simulator)."""


class PortOpenError(TildeError, serial.SerialException):  # type: ignore[misc]  # pyserial has no stubs
    """A port could not be opened (missing, busy, no permission). Also a
    serial.SerialException, so code that caught pyserial's error still does."""

    def __init__(self, port: str, cause: BaseException) -> None:
        text = str(cause)
        hint = ""
        low = text.lower()
        if "permission denied" in low or "errno 13" in low:
            hint = " (no permission: add your user to the 'dialout' group, then log in again)"
        elif "busy" in low or "errno 16" in low:
            hint = " (another program has it open: close the serial monitor)"
        elif "no such file" in low or "errno 2" in low:
            hint = " (no such device: is the board plugged in? `tilde_sdk.link.discovery.find_boards()` lists ports)"
        elif "connection refused" in low:
            hint = " (nothing listens there: is the simulator running?)"
        super().__init__(f"cannot open {port}: {text}{hint}")
        self.port = port
        self.cause = cause


class BoardNotFoundError(TildeError, LookupError):
    """No port matches a board spec (serial:<SN>, vid:pid, virtual:deltahand, ...)."""

    def __init__(self, spec: str, detail: str = "") -> None:
        super().__init__(f"no board matches {spec!r}" + (f": {detail}" if detail else ""))
        self.spec = spec


class AmbiguousBoardError(TildeError, LookupError):
    """Several ports match a board spec; `candidates` are their descriptions."""

    def __init__(self, spec: str, candidates: Sequence[str], hint: str = "") -> None:
        listing = "; ".join(candidates)
        tail = f". {hint}" if hint else ""
        super().__init__(f"{len(candidates)} boards match {spec!r}: {listing}{tail}")
        self.spec = spec
        self.candidates = list(candidates)


# Readable reasons for every fault code (shared by the boards' clients and the CLI).
FAULT_REASONS: dict[FaultCode, str] = {
    FaultCode.NONE: "no fault",
    FaultCode.WATCHDOG: "no valid target arrived within the watchdog time",
    FaultCode.STALL: "the motor pushed at full effort without moving; it is switched off",
    FaultCode.ADC_RANGE: "the position reading is outside its valid range (open or shorted potentiometer?)",
    FaultCode.ADC_TIMEOUT: "an ADC stopped answering",
    FaultCode.I2C_ERROR: "an I2C transfer failed (cable, pull-ups?)",
    FaultCode.ESTOP: "emergency stop requested",
    FaultCode.LOOP_OVERRUN: "the control loop missed its deadline",
    FaultCode.CALIBRATION_DEFAULTS: "stored configuration missing or corrupt; defaults are in use",
    FaultCode.TWIN_LINK_LOST: "no frame from the twin link within the watchdog time",
    FaultCode.MOTOR_BOARD_LOST: (
        "a motor FeatherWing stopped answering or came back reset (its supply?); every motor is off "
        "until it is set up again, then the hand resumes by itself"
    ),
}


def fault_detail_text(code: FaultCode | int, detail: int) -> str:
    """What a fault's detail says, readable; "" when it says nothing more than the number."""
    if code == FaultCode.MOTOR_BOARD_LOST:
        addr, mode1, status = detail & 0xFF, (detail >> 8) & 0xFF, (detail >> 16) & 0xFF
        if status:
            return f"motor board 0x{addr:02X}: no transfer (I2C status {status})"
        return f"motor board 0x{addr:02X}: MODE1 read 0x{mode1:02X}"
    return ""

NO_JOINT = 255  # FAULT.joint when no joint is involved


class FaultError(TildeError):
    """A board fault, raised by clients (e.g. a DeltaHand command refused while a fault is
    latched, or a FAULT message turned into an exception).

    `code` is the FaultCode (or the raw number for a code this SDK does not know), `joint`
    the joint involved or None, `detail` the fault-specific reading or time, `reason` a
    readable explanation."""

    def __init__(
        self,
        code: FaultCode | int,
        joint: int | None = None,
        detail: int = 0,
        reason: str | None = None,
        *,
        mcu_time_us: int | None = None,
        fault_flags: int = 0,
    ) -> None:
        try:
            code = FaultCode(int(code))
        except ValueError:
            code = int(code)
        if joint is not None and joint == NO_JOINT:
            joint = None
        if reason is None:
            reason = FAULT_REASONS.get(code, "unknown fault") if isinstance(code, FaultCode) else "unknown fault"
        name = code.name if isinstance(code, FaultCode) else f"fault {code}"
        where = f" on joint {joint}" if joint is not None else ""
        said = fault_detail_text(code, detail)
        super().__init__(f"{name}{where}: {reason} (detail {detail}{': ' + said if said else ''})")
        self.code = code
        self.joint = joint
        self.detail = detail
        self.reason = reason
        self.mcu_time_us = mcu_time_us
        self.fault_flags = fault_flags

    @classmethod
    def from_fault(cls, msg: Fault, reason: str | None = None) -> FaultError:
        """The exception for one FAULT message."""
        return cls(msg.fault, msg.joint, msg.detail, reason, mcu_time_us=msg.mcu_time_us, fault_flags=msg.fault_flags)

    @staticmethod
    def flags_to_codes(fault_flags: int) -> list[FaultCode | int]:
        """The codes whose bits (1 << code) are set in a fault_flags field."""
        out: list[FaultCode | int] = []
        for bit in range(16):
            if fault_flags & (1 << bit):
                try:
                    out.append(FaultCode(bit))
                except ValueError:
                    out.append(bit)
        return out


__all__ = [
    "FAULT_REASONS",
    "NO_JOINT",
    "AmbiguousBoardError",
    "BoardNotFoundError",
    "DeviceTimeoutError",
    "DisconnectedError",
    "FaultError",
    "NackError",
    "PortOpenError",
    "ProtocolMismatchError",
    "TildeError",
    "WriteTimeoutError",
    "fault_detail_text",
]
