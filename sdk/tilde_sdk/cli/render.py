"""Shared rendering: tables for the library's data (boards, INFO, monitor snapshots)."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING

from rich.console import Group, RenderableType
from rich.progress_bar import ProgressBar
from rich.table import Table
from rich.text import Text

from ..hand.limits import STROKE_MM

if TYPE_CHECKING:
    from ..tools.monitor import BoardInfo, Snapshot



def kv_table(title: str, rows: Iterable[tuple[str, RenderableType]]) -> Table:
    t = Table(title=title, show_header=False, title_justify="left")
    t.add_column(style="bold")
    t.add_column()
    for k, v in rows:
        t.add_row(k, v)
    return t


def table(title: str, headers: Sequence[str], rows: Iterable[Sequence[RenderableType]]) -> Table:
    t = Table(title=title, title_justify="left")
    for h in headers:
        t.add_column(h)
    for r in rows:
        t.add_row(*r)
    return t


def info_table(info: BoardInfo) -> Table:
    match = (
        Text(f"0x{info.schema_hash:08X} (matches this SDK)", style="green")
        if info.schema_match
        else Text(f"0x{info.schema_hash:08X} MISMATCH: {info.mismatch}", style="bold red")
    )
    return kv_table(
        f"{info.port}",
        [
            ("board", info.kind),
            ("firmware", info.firmware),
            ("protocol", f"v{info.protocol_version}"),
            ("schema hash", match),
            ("uid", info.uid),
            ("joints", str(info.n_joints)),
            ("capabilities", ", ".join(info.capabilities) or "-"),
            ("status", ", ".join(info.status) or "-"),
        ],
    )


def _opt(v: int | None) -> str:
    return "-" if v is None else str(v)


def _count(v: int | None) -> Text:
    return Text(_opt(v), style="red" if v else "")


def snapshot_view(s: Snapshot) -> RenderableType:
    """A monitor frame: header, stream rates, link errors, joints, faults."""
    loop = f", loop {s.loop_hz} Hz" if s.loop_hz else ""
    head = Text.assemble((f"{s.board}", "bold"), f" on {s.port}  mode ", (s.mode, "bold cyan"), f"{loop}  ")
    head.append(f"{s.elapsed_s:.1f} s", style="dim")
    streams = table(
        "streams", ["stream", "frames", "rate (Hz)"], [(r.name, str(r.frames), f"{r.rate_hz:.1f}") for r in s.streams]
    )
    ln = s.link
    link = table(
        "link errors",
        ["", "lost", "CRC", "other rejects", "seq restarts", "tx dropped"],
        [
            ("host saw", _count(ln.lost), _count(ln.crc), _count(ln.other_rejects), _count(ln.seq_restarts), "-"),
            ("board saw", _count(ln.board_rx_lost), _count(ln.board_crc), _count(ln.board_other_rejects), "-",
             _count(ln.board_tx_dropped)),
        ],
    )  # fmt: skip
    rows = []
    for j in s.joints:
        bar = ProgressBar(total=STROKE_MM, completed=max(0.0, min(STROKE_MM, j.value_mm)), width=20)
        tgt = "-" if j.target_mm is None else f"{j.target_mm:.2f}"
        rows.append((str(j.joint), str(j.joint // 3), bar, f"{j.value_mm:.2f}", tgt, _opt(j.effort_permille)))
    joints = table("joints (mm)", ["joint", "finger", "0 .. 20 mm", "value", "target", "effort ‰"], rows)
    faults: RenderableType = (
        Text("\n".join(s.faults), style="bold red") if s.faults else Text("no faults latched", style="green")
    )
    parts: list[RenderableType] = [head, streams, link, joints, faults]
    if s.status:
        parts.append(Text("\n".join(s.status), style="yellow"))
    return Group(*parts)
