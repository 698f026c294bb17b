"""Renders the schema's behaviour section: the tables of docs/protocol.md and
sdk/tilde_sdk/protocol/behaviour.py (the rows the conformance tests run)."""

from __future__ import annotations

from .behaviour import Behaviour, RequestRule
from .schema import Schema


def _need(s: Schema) -> Behaviour:
    if s.behaviour is None:
        raise ValueError("the schema has no behaviour section")
    return s.behaviour


def _names(s: Schema) -> tuple[dict[int, str], dict[str, dict[int, str]]]:
    params = {p.id: p.name for p in s.params}
    enums = {e.name: {v.value: v.name for v in e.values} for e in s.enums}
    return params, enums


def _sent(s: Schema, r: RequestRule) -> str:
    params, enums = _names(s)
    msg = next(m for m in s.messages if m.name == r.request)
    out = []
    for k, v in r.send:
        f = next(f for f in msg.fields if f.name == k)
        if v == -1 and k == "host_schema_hash":
            txt = "this schema's hash"
        elif k == "param" and v in params:
            txt = params[v]
        elif f.enum is not None and v in enums[f.enum]:
            txt = enums[f.enum][v]
        elif k in ("mask", "token", "host_schema_hash"):
            txt = f"0x{v:X}"
        else:
            txt = str(v)
        out.append(f"{k} {txt}")
    return ", ".join(out)


def _detail(s: Schema, r: RequestRule) -> str:
    params, _ = _names(s)
    if r.detail is None:
        return ""
    if isinstance(r.detail, str):
        return f"the {r.detail[1:]} sent"
    return params.get(r.detail, str(r.detail)) if r.detail != 0 else "0"


def render_doc(s: Schema) -> list[str]:
    b = _need(s)
    o = [
        "## Behaviour",
        "",
        "What the boards do with the frames above. These tables are the definition: "
        "`hil/test_conformance.py` sends every request row in every mode it names and every decoder row to both "
        "boards (the virtual ones in `make test`; real ones with `--telehand-port` / `--deltahand-port`) and fails "
        "on any reply, counter or mode these tables do not declare.",
        "",
        "### Boards",
        "",
        "| board | modes | boots in | requests it serves | host link | twin link |",
        "|---|---|---|---|---|---|",
    ]
    for bb in b.boards:
        o.append(
            f"| {bb.name} | {', '.join(bb.modes)} | {bb.boot_mode} | {', '.join(bb.requests)} | {bb.host_link} "
            f"| {bb.twin_link} |"
        )
    ids = {bb.name: [m for m in s.messages if m.name not in bb.requests] for bb in b.boards}
    o += [""]
    for bb in b.boards:
        o.append(
            f"Every other id of this schema sent to the {bb.name} ("
            + ", ".join(f"0x{m.id:02X} {m.name}" for m in ids[bb.name])
            + ") gets NACK UNKNOWN_MESSAGE, detail the id, in every mode."
        )
        o.append("")
    o += ["### Link rules", "", "| topic | rule |", "|---|---|"]
    o += [f"| {r.topic} | {r.rule} |" for r in b.link]
    o += [
        "",
        "### Decoder",
        "",
        "The checks in the order the decoder makes them; the first that fails rejects the frame, raises its "
        "STATS counter (and no other) and gets no reply.",
        "",
        "| # | check | counter | test frame | meaning |",
        "|---|---|---|---|---|",
    ]
    for i, d in enumerate(b.decoder, 1):
        o.append(f"| {i} | {d.check} | {d.counter or 'none'} | {d.frame} | {d.doc} |")
    o += [
        "",
        "### Replies",
        "",
        "Per request: on which board, in which modes, what is sent (fields not named are 0), the one reply, the "
        "NACK's detail and the mode after (blank: unchanged). *after* lists requests sent first, in that mode. "
        "CONFIG_SET checks, in order: write modes (BAD_MODE), the parameter on this board (UNKNOWN_PARAM), the "
        "index (BAD_INDEX), read-only (READ_ONLY), the range (OUT_OF_RANGE), allowed values (BAD_VALUE), then "
        "the parameters it is limited by (OUT_OF_RANGE naming the limiting parameter). CONFIG_STORE: the mode "
        "(BAD_MODE), the action (BAD_VALUE), the board's own checks.",
        "",
    ]
    for req in dict.fromkeys(r.request for r in b.requests):
        o += [f"#### {req}", "", "| boards | modes | sent | reply | detail | mode after | notes |"]
        o.append("|---|---|---|---|---|---|---|")
        for r in b.requests:
            if r.request != req:
                continue
            modes = "any" if r.any_mode else ", ".join(r.modes)
            if r.fresh:
                modes += " (fresh storage)"
            after = "; ".join(f"{a.request} " + ", ".join(f"{k} {v}" for k, v in a.send) for a in r.after)
            reply = f"NACK {r.error}" if r.reply == "NACK" else r.reply
            notes = " ".join(x for x in [f"after: {after}." if after else "", r.doc] if x)
            o.append(
                f"| {', '.join(r.boards)} | {modes} | {_sent(s, r)} | {reply} | {_detail(s, r)} | {r.then or ''} "
                f"| {notes} |"
            )
        o.append("")
    return o


def render_py(s: Schema) -> str:
    b = _need(s)
    o = [
        '"""GENERATED by tools/protogen from protocol/tilde.yaml. Do not edit; run `make generate`.',
        "",
        "The boards' behaviour as the schema declares it (docs/protocol.md, Behaviour): the rows",
        'the conformance tests run, one per board and mode."""',
        "",
        "from __future__ import annotations",
        "",
        "from .base import BehaviourRule, DecoderRule",
        "",
        "# In a rule's fields: the schema hash (messages.SCHEMA_HASH).",
        "HASH = -1",
        "",
        "BOARD_MODES: dict[str, tuple[str, ...]] = {",
    ]
    o += [f'    "{bb.name}": {bb.modes!r},' for bb in b.boards]
    o += ["}", "", "BOARD_REQUESTS: dict[str, tuple[str, ...]] = {"]
    o += [f'    "{bb.name}": {bb.requests!r},' for bb in b.boards]
    o += ["}", "", "# The decoder's checks, in order.", "DECODER: tuple[DecoderRule, ...] = ("]
    o += [f"    DecoderRule({d.check!r}, {d.counter!r}, {d.doc!r})," for d in b.decoder]
    o += [")", "", "RULES: tuple[BehaviourRule, ...] = ("]
    for r in b.requests:
        for board in r.boards:
            for mode in r.modes_on(b.board(board)):
                after = tuple((a.request, a.send) for a in r.after)
                o.append(
                    f"    BehaviourRule({board!r}, {mode!r}, {r.request!r}, {r.send!r}, {r.reply!r}, {r.error!r}, "
                    f"{r.detail!r}, {r.then!r}, {after!r}, {r.fresh!r}),"
                )
    o += [")", ""]
    return "\n".join(o)
