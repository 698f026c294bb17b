"""A live view of a DAgger session for rich.live.Live: the phase, and while the person
matches the TeleHand to the hand, the per-joint mismatch table."""

from __future__ import annotations

from rich.console import Group, RenderableType
from rich.table import Table
from rich.text import Text

from tilde_sdk.twin import HandoverUpdate

from .results import DaggerStatus

_HINTS = {
    "policy": "policy driving - n / right arrow (or the gesture): take over, q: quit",
    "handover": "match the TeleHand to the hand - d: cancel, q: quit",
    "correction": "you drive (recording) - n / right arrow (or the gesture): give back, d: discard, q: save and quit",
    "done": "done",
}


def mismatch_table(u: HandoverUpdate) -> Table:
    """One row per joint: TeleHand, DeltaHand and their difference; joints still off in red."""
    mis = u.mismatch
    t = Table(title=f"held {u.held_s:.2f} / {u.hold_s:.2f} s within {mis.threshold_mm:g} mm", expand=False)
    for col in ("joint", "finger.act", "TeleHand mm", "DeltaHand mm", "mismatch mm"):
        t.add_column(col, justify="right")
    for r in mis.rows():
        style = "green" if r.ok else "bold red"
        t.add_row(
            str(r.joint),
            f"{r.finger}.{r.actuator}",
            f"{r.tele_mm:.2f}",
            f"{r.hand_mm:.2f}",
            Text(f"{r.mismatch_mm:+.2f}", style=style),
        )
    return t


def status_view(s: DaggerStatus) -> RenderableType:
    head = Text.assemble(
        (f"{s.phase:<10}", "bold"),
        f" {s.elapsed_s:6.1f} s   corrections saved: {s.corrections}   ",
        (_HINTS[s.phase], "dim"),
    )
    parts: list[RenderableType] = [head]
    if s.samples:
        parts.append(Text("  ".join(f"{k} {v}" for k, v in s.samples.items())))
    if s.handover is not None:
        parts.append(mismatch_table(s.handover))
    return Group(*parts)
