"""Loads and validates the schema's `behaviour` section: what each board answers to each
request in each mode, the decoder's checks in order, and the link rules."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

REPLIES = ("none", "ACK", "NACK", "INFO", "PONG", "CONFIG_VALUE", "STATS")
DECODER_CHECKS = ("empty", "too_long", "cobs", "short", "crc", "version", "unknown_id", "length")


class BehaviourError(ValueError):
    """The behaviour section is inconsistent; the message says where."""


@dataclass(frozen=True)
class BoardBehaviour:
    name: str
    modes: tuple[str, ...]
    boot_mode: str
    requests: tuple[str, ...]
    host_link: str
    twin_link: str


@dataclass(frozen=True)
class LinkRule:
    topic: str
    rule: str


@dataclass(frozen=True)
class DecoderCheck:
    check: str
    counter: str | None
    frame: str
    doc: str


@dataclass(frozen=True)
class Step:
    """A request sent before the one a rule is about: message name and its fields."""

    request: str
    send: tuple[tuple[str, int], ...]


@dataclass(frozen=True)
class RequestRule:
    request: str
    boards: tuple[str, ...]
    modes: tuple[str, ...]  # () when any_mode
    any_mode: bool
    send: tuple[tuple[str, int], ...]  # field -> value, resolved to numbers
    reply: str
    error: str | None
    detail: int | str | None  # a number, or "=field"
    then: str | None
    after: tuple[Step, ...]
    fresh: bool
    doc: str

    def modes_on(self, board: BoardBehaviour) -> tuple[str, ...]:
        return board.modes if self.any_mode else self.modes


@dataclass(frozen=True)
class Behaviour:
    boards: tuple[BoardBehaviour, ...]
    link: tuple[LinkRule, ...]
    decoder: tuple[DecoderCheck, ...]
    requests: tuple[RequestRule, ...]

    def board(self, name: str) -> BoardBehaviour:
        return next(b for b in self.boards if b.name == name)

    def canonical(self) -> dict[str, Any]:
        """The part a host and a board must agree on: everything but the prose."""
        return {
            "boards": [(b.name, list(b.modes), list(b.requests)) for b in self.boards],
            "decoder": [(d.check, d.counter) for d in self.decoder],
            "requests": [
                (
                    r.request,
                    list(r.boards),
                    "any" if r.any_mode else list(r.modes),
                    [list(kv) for kv in r.send],
                    r.reply,
                    r.error,
                    r.detail,
                    r.then,
                    [(a.request, [list(kv) for kv in a.send]) for a in r.after],
                    r.fresh,
                )
                for r in self.requests
            ],
        }


class _Names:
    """What the behaviour section may name, from the rest of the schema."""

    def __init__(self, s: Any) -> None:
        self.messages: dict[str, Any] = {m.name: m for m in s.messages}
        self.enums: dict[str, dict[str, int]] = {e.name: {v.name: v.value for v in e.values} for e in s.enums}
        self.params: dict[str, int] = {p.name: p.id for p in s.params}
        self.stats_fields = {f.name for f in self.messages["STATS"].fields}
        self.hash_value = 0  # HASH in a rule's fields: filled in once the hash is known

    def value(self, msg: str, field: str, v: Any, where: str) -> int:
        f = next((f for f in self.messages[msg].fields if f.name == field), None)
        if f is None:
            raise BehaviourError(f"{where}: {msg} has no field {field}")
        if isinstance(v, bool) or not isinstance(v, (int, str)):
            raise BehaviourError(f"{where}: {field} must be a number or a name, not {v!r}")
        if isinstance(v, int):
            return v
        if v == "HASH":
            return -1  # the schema hash, substituted by whoever sends it
        if field == "param" and v in self.params:
            return self.params[v]
        if f.enum is not None and v in self.enums[f.enum]:
            return self.enums[f.enum][v]
        raise BehaviourError(f"{where}: {field}: unknown name {v!r}")

    def fields(self, msg: str, send: Any, where: str) -> tuple[tuple[str, int], ...]:
        if not isinstance(send, dict):
            raise BehaviourError(f"{where}: send must be a mapping of field to value")
        return tuple((str(k), self.value(msg, str(k), v, where)) for k, v in send.items())


def _str_list(v: Any, where: str) -> tuple[str, ...]:
    if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
        raise BehaviourError(f"{where}: expected a list of names")
    return tuple(v)


def load_behaviour(raw: dict[str, Any], s: Any) -> Behaviour:
    n = _Names(s)
    modes_all = set(n.enums["Mode"])
    boards = []
    for name, b in (raw.get("boards") or {}).items():
        where = f"behaviour.boards.{name}"
        if name not in {"deltahand", "telehand"}:
            raise BehaviourError(f"{where}: unknown board")
        bmodes = _str_list(b.get("modes"), f"{where}.modes")
        reqs = _str_list(b.get("requests"), f"{where}.requests")
        if not set(bmodes) <= modes_all:
            raise BehaviourError(f"{where}.modes: {sorted(set(bmodes) - modes_all)} are not Mode values")
        for r in reqs:
            if r not in n.messages or "h2d" not in n.messages[r].dirs:
                raise BehaviourError(f"{where}.requests: {r} is not a host-to-device message")
        boards.append(
            BoardBehaviour(name, bmodes, str(b.get("boot_mode", "")), reqs, str(b["host_link"]), str(b["twin_link"]))
        )
    if {b.name for b in boards} != {"deltahand", "telehand"}:
        raise BehaviourError("behaviour.boards: need deltahand and telehand")
    by_board = {b.name: b for b in boards}

    link = tuple(LinkRule(str(r["topic"]), " ".join(str(r["rule"]).split())) for r in raw.get("link") or [])

    decoder = []
    for d in raw.get("decoder") or []:
        where = f"behaviour.decoder.{d.get('check')}"
        counter = d.get("counter")
        if counter is not None and counter not in n.stats_fields:
            raise BehaviourError(f"{where}: {counter} is not a STATS field")
        decoder.append(DecoderCheck(str(d["check"]), counter, str(d.get("frame", "")), str(d.get("doc", ""))))
    if tuple(d.check for d in decoder) != DECODER_CHECKS:
        raise BehaviourError(f"behaviour.decoder: the checks must be, in order, {', '.join(DECODER_CHECKS)}")

    rules = []
    for i, r in enumerate(raw.get("requests") or []):
        req = str(r.get("request"))
        where = f"behaviour.requests[{i}] ({req})"
        rb = _str_list(r.get("boards"), f"{where}.boards")
        for b in rb:
            if b not in by_board:
                raise BehaviourError(f"{where}: unknown board {b}")
            if req not in by_board[b].requests:
                raise BehaviourError(f"{where}: {req} is not a request of the {b}")
        any_mode = r.get("modes") == "any"
        modes: tuple[str, ...] = ()
        if not any_mode:
            modes = _str_list(r.get("modes"), f"{where}.modes")
            for b in rb:
                if not set(modes) <= set(by_board[b].modes):
                    raise BehaviourError(f"{where}: the {b} has no mode {sorted(set(modes) - set(by_board[b].modes))}")
        reply = str(r.get("reply"))
        if reply not in REPLIES:
            raise BehaviourError(f"{where}: reply must be one of {', '.join(REPLIES)}")
        error = r.get("error")
        if (reply == "NACK") != (error is not None):
            raise BehaviourError(f"{where}: a NACK, and only a NACK, names its error")
        if error is not None and error not in n.enums["Error"]:
            raise BehaviourError(f"{where}: unknown error {error}")
        send = n.fields(req, r.get("send") or {}, where)
        detail: int | str | None = None
        if reply == "NACK":
            d = r.get("detail")
            if isinstance(d, str) and d.startswith("="):
                if d[1:] not in dict(send):
                    raise BehaviourError(f"{where}: detail {d} names a field the rule does not send")
                detail = d
            elif isinstance(d, str) and d in n.params:
                detail = n.params[d]
            elif isinstance(d, int) and not isinstance(d, bool):
                detail = d
            else:
                raise BehaviourError(f"{where}: a NACK's detail is a number, a parameter or =field, not {d!r}")
        then = r.get("then")
        if then is not None and any(then not in by_board[b].modes for b in rb):
            raise BehaviourError(f"{where}: then {then} is not a mode of every board named")
        after = []
        for a in r.get("after") or []:
            if not isinstance(a, dict) or len(a) != 1:
                raise BehaviourError(f"{where}: each `after` step is {{REQUEST: {{fields}}}}")
            ((aname, afields),) = a.items()
            if any(aname not in by_board[b].requests for b in rb):
                raise BehaviourError(f"{where}: after: {aname} is not a request of every board named")
            after.append(Step(aname, n.fields(aname, afields or {}, where)))
        rules.append(
            RequestRule(
                req,
                rb,
                modes,
                any_mode,
                send,
                reply,
                error,
                detail,
                then,
                tuple(after),
                bool(r.get("fresh", False)),
                " ".join(str(r.get("doc", "")).split()),
            )
        )
    _check_coverage(rules, boards)
    return Behaviour(tuple(boards), link, tuple(decoder), tuple(rules))


def _check_coverage(rules: list[RequestRule], boards: list[BoardBehaviour]) -> None:
    """Every request of every board in every mode has a rule, and no two rules disagree."""
    seen: dict[tuple[Any, ...], RequestRule] = {}
    for b in boards:
        for req in b.requests:
            for mode in b.modes:
                if not any(
                    r.request == req and b.name in r.boards and mode in r.modes_on(b) and not r.fresh for r in rules
                ):
                    raise BehaviourError(f"behaviour.requests: nothing says what the {b.name} answers {req} in {mode}")
    by_name = {b.name: b for b in boards}
    for r in rules:
        for bn in r.boards:
            for mode in r.modes_on(by_name[bn]):
                key = (bn, mode, r.request, r.send, r.after, r.fresh)
                if key in seen:
                    raise BehaviourError(
                        f"behaviour.requests: two rules for {r.request} {dict(r.send)} on the {bn} in {mode}"
                    )
                seen[key] = r
