"""Opening a board by what names it (a spec, a path, a BoardPort from find_boards) as a Device or
one of the clients, checking that the board that answered is of the kind the spec promised."""

from __future__ import annotations

from typing import Any, TypeVar, overload

from ..errors import BoardNotFoundError
from ..protocol import messages as m
from .device import Device
from .discovery import BOARD_KIND_NAMES, BoardPort, resolve_board

D = TypeVar("D", bound="Device")


@overload
def open_board(spec: str | BoardPort, cls: None = None, **kwargs: Any) -> Device: ...


@overload
def open_board(spec: str | BoardPort, cls: type[D], **kwargs: Any) -> D: ...


def open_board(spec: str | BoardPort, cls: type[Any] | None = None, **kwargs: Any) -> Any:
    """Opens the board `spec` names with `cls` (default Device; DeltaHand, TeleHand work
    too) and checks that the board that answered is of the kind the spec promised.
    The Device keeps the spec, so a reconnect finds the board again even when its tty
    number changed. kwargs go to the class (timeout, reconnect, ...)."""
    target = spec.spec if isinstance(spec, BoardPort) else spec
    board = spec if isinstance(spec, BoardPort) else resolve_board(target)
    klass: type[Device] = Device if cls is None else cls
    dev = klass(target, **kwargs)
    info = dev.info
    if board.kind is not None and info is not None and not board.clone:
        got = BOARD_KIND_NAMES.get(info.board_kind)
        if got is not None and got != board.kind:
            dev.close()
            raise BoardNotFoundError(target, f"{board.url} answered as a {m.BoardKind(info.board_kind).name}")
    return dev
