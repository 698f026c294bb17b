"""Which items a run sends, and what the model says each one is.

An item goes out only if none of the valid frames in it could change the board: its
configuration, its stored data, its faults or (but for invalid values) its mode."""

from __future__ import annotations

from collections import Counter

from ...protocol import Message
from ...protocol import messages as m
from .kinds import EXPECT, FuzzItem
from .model import classify
from .report import FuzzReport

MAX_MISMATCHES = 20  # kept in the report, of the items not classified as built


def is_safe(msg: Message) -> bool:
    """Whether a valid frame of `msg` may reach the board (see the module doc)."""
    if isinstance(msg, m.ConfigSet):
        spec = m.PARAMS.get(msg.param)
        return spec is None or not spec.min <= msg.value <= spec.max
    if isinstance(msg, m.SetMode):
        return msg.mode not in {int(x) for x in m.Mode}
    if isinstance(msg, m.ConfigStore):
        return msg.action not in {int(x) for x in m.ConfigAction}
    return not isinstance(msg, m.FaultClear)


class ItemLedger:
    """The items sent, counted in the report by kind and by the model's outcome, checked
    against the outcome each kind was built for; and every out-of-limits CONFIG_SET sent,
    which the board must not accept."""

    def __init__(self, report: FuzzReport) -> None:
        self._report = report
        self._outcomes: dict[str, Counter[str]] = {}
        self._bad_configs: set[tuple[int, int, int]] = set()

    def admit(self, item: FuzzItem) -> bool:
        """Accounts for `item` and says True, or says False if it is withheld as unsafe."""
        r = self._report
        outs, msgs = classify(item.data)
        if not all(is_safe(x) for x in msgs):
            r.skipped_unsafe += 1
            return False
        r.items += 1
        r.items_by_kind[item.kind] = r.items_by_kind.get(item.kind, 0) + 1
        oc = self._outcomes.setdefault(item.kind, Counter())
        for o in outs or ["none"]:
            oc[o] += 1
        want = EXPECT.get(item.kind)
        if want is not None and outs != [want] and len(r.intent_mismatches) < MAX_MISMATCHES:
            r.intent_mismatches.append(f"{item.kind} item {item.data.hex()} gave {outs}")
        self._bad_configs |= {(x.param, x.index, x.value) for x in msgs if isinstance(x, m.ConfigSet)}
        return True

    def outcomes_by_kind(self) -> dict[str, dict[str, int]]:
        return {k: dict(v) for k, v in self._outcomes.items()}

    def bad_configs_accepted(self, values: list[m.ConfigValue]) -> int:
        """How many of the board's CONFIG_VALUE answers took an out-of-limits CONFIG_SET."""
        return sum(1 for v in values if (v.param, v.index, v.value) in self._bad_configs)
