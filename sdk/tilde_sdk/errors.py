"""Precise exceptions of the SDK. Catch TildeError for all of them."""

from __future__ import annotations

from .protocol.handshake import ProtocolMismatchError
from .protocol.messages import Error


class TildeError(Exception):
    """Base of every SDK error."""


class DeviceTimeoutError(TildeError, TimeoutError):
    """A request got no answer in time (after all retries)."""

    def __init__(self, what: str, timeout: float, attempts: int) -> None:
        super().__init__(f"no answer to {what} within {timeout:.3f} s ({attempts} attempt(s))")
        self.what = what
        self.timeout = timeout
        self.attempts = attempts


class NackError(TildeError):
    """The board refused a request; `error` says why, `detail` names the limit or field."""

    def __init__(self, request: str, error: int, detail: int) -> None:
        try:
            name = Error(error).name
        except ValueError:
            name = f"error {error}"
        super().__init__(f"{request} refused: {name} (detail {detail})")
        self.request = request
        self.error = error
        self.detail = detail

    @property
    def code(self) -> Error | int:
        try:
            return Error(self.error)
        except ValueError:
            return self.error


class DisconnectedError(TildeError, ConnectionError):
    """The port went away (unplugged board, closed pty, killed simulator)."""


__all__ = ["DeviceTimeoutError", "DisconnectedError", "NackError", "ProtocolMismatchError", "TildeError"]
