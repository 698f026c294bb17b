"""`tilde view EPISODE`: a recorded episode in the Rerun viewer; and the `--view` flags of the live
commands (monitor, teleop, record; tilde-policy run), which show the boards while they run."""

from __future__ import annotations

import argparse
import contextlib
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from .common import Subparsers, Ui, add_command
from .render import kv_table

if TYPE_CHECKING:
    from ..tools.view import LiveView

TIMELINES = "timeline host_time: the host's receive time; deltahand_clock / telehand_clock: each board's own clock"


def register(sub: Subparsers) -> None:
    p = add_command(
        sub,
        "view",
        _view,
        "show a recorded episode in the Rerun viewer (joints, sliders, fingertips, camera, faults)",
        "Sends an episode's recorded streams to the Rerun viewer (started unless one is running), or with "
        "--save to an .rrd file, on the recorded timeline. Needs rerun-sdk: pip install 'tilde_sdk[view]'.",
    )
    p.add_argument("episode", help="an episode folder (a recording's episode_NNNNNN)")
    p.add_argument("--save", metavar="FILE.rrd", help="write an .rrd file instead of opening the viewer")


def add_view_flags(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("live view (Rerun; pip install 'tilde_sdk[view]')")
    g.add_argument("--view", action="store_true", help="show the boards live in the Rerun viewer (started if needed)")
    g.add_argument("--view-save", metavar="FILE.rrd", help="write the live view to an .rrd file (no window)")


@contextlib.contextmanager
def live_view(args: argparse.Namespace, name: str, cameras: Sequence[str] = ()) -> Iterator[LiveView | None]:
    """The live view the flags ask for (None without them). Enter it before opening the boards, so a
    missing rerun-sdk fails before anything moves."""
    if not (args.view or args.view_save):
        yield None
        return
    from ..tools.view import LiveView, ViewLogger, open_view

    with (
        open_view(name, spawn=args.view, save=args.view_save, cameras=cameras) as rec,
        LiveView(ViewLogger(rec, origin=time.monotonic())) as view,
    ):
        yield view


def _view(args: argparse.Namespace, ui: Ui) -> int:
    from ..recorder.reader import load_episode
    from ..tools.view import open_view, view_episode

    path = Path(args.episode)
    with load_episode(path) as ep, open_view(path.name, spawn=args.save is None, save=args.save,
                                             cameras=list(ep.cameras)) as rec:  # fmt: skip
        sent = view_episode(rec, ep)
    rows = [(stream, str(n)) for stream, n in sent.items()]
    rows.append(("sent to", args.save or "the Rerun viewer"))
    ui.out.print(kv_table(f"view {path.name}", rows))
    ui.note(TIMELINES)
    return 0
