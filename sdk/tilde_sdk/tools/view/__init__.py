"""The rig in Rerun, live or recorded: `tilde monitor|teleop|record --view`, `tilde-policy run --view`,
`tilde view EPISODE`. Rerun is the optional extra `view` (`pip install 'tilde_sdk[view]'`).

    with open_view("teleop", save="teleop.rrd") as rec, LiveView(ViewLogger(rec, origin=time.monotonic())) as view:
        view.attach(hand)                              # JOINT_STATE, FAULT; a TeleHand: SLIDERS
    with open_view("episode_000003", spawn=True) as rec:
        view_episode(rec, load_episode("demos/episode_000003"))

The entities and timelines are listed in logger.py (one definition for both).
"""

from __future__ import annotations

EXTRA_HINT = "the view needs rerun-sdk, the optional extra `view`: pip install 'tilde_sdk[view]'"

try:
    import rerun as rr
except ImportError as exc:  # the CLIs turn this into their missing-package exit, naming the extra
    raise ImportError(EXTRA_HINT, name="rerun") from exc

import contextlib  # noqa: E402
import logging  # noqa: E402
import shutil  # noqa: E402
import sys  # noqa: E402
from collections.abc import Iterator, Sequence  # noqa: E402
from pathlib import Path  # noqa: E402

from .episode import episode_origin, view_episode  # noqa: E402
from .live import LiveView  # noqa: E402
from .logger import ViewLogger, blueprint  # noqa: E402

APPLICATION = "tilde"
log = logging.getLogger(__name__)

__all__ = ["EXTRA_HINT", "LiveView", "ViewLogger", "blueprint", "episode_origin", "open_view", "view_episode"]


@contextlib.contextmanager
def open_view(
    name: str, *, spawn: bool = False, save: str | Path | None = None, cameras: Sequence[str] = ()
) -> Iterator[rr.RecordingStream]:
    """A Rerun recording named `name`, sent to a viewer (`spawn`: started unless one is running) and/or
    written to an .rrd file (`save`, no window); the layout shows `cameras`. Flushed and closed on exit."""
    if not spawn and save is None:
        raise ValueError("open_view: give spawn=True, save=PATH or both")
    rec = rr.RecordingStream(APPLICATION)
    sinks: list[rr.FileSink | rr.GrpcSink] = []
    if save is not None:
        sinks.append(rr.FileSink(str(save)))
    if spawn:  # the viewer is rerun-sdk's `rerun` script: on PATH, or beside this Python when not activated
        beside = Path(sys.executable).with_name("rerun")
        exe = shutil.which("rerun") or (str(beside) if beside.exists() else None)
        rr.spawn(connect=False, executable_path=exe, recording=rec)
        sinks.append(rr.GrpcSink())
    rec.set_sinks(*sinks, default_blueprint=blueprint(cameras))
    rec.send_recording_name(name)
    try:
        yield rec
    finally:
        try:
            rec.flush()
        except RuntimeError as exc:  # e.g. a viewer that never came up (no display): the command's work stands
            log.warning("tilde view: not everything reached the viewer (%s)", exc)
        rec.disconnect()
