"""A recorded episode into Rerun: the live view's entities, on the recorded timeline.

    with open_view("episode_000003", save="ep3.rrd") as rec:
        view_episode(rec, load_episode("demos/episode_000003"))

`host_time` is each row's recorded host receive time (camera frames: capture time) from the
episode's start (meta.json's start_host_time); the board clock timelines are the rows'
mcu_time_us. Faults are the changes of JOINT_STATE's fault bits (an episode keeps no FAULT
messages, so an entry names the fault and its reason, not its joint).
"""

from __future__ import annotations

import numpy as np
import rerun as rr

from ...hand.kinematics import HandKinematics
from ...recorder.episode_format import JOINT_STATE, SLIDERS, camera_stream
from ...recorder.reader import Episode
from .logger import ViewLogger

FRAMES_PER_BATCH = 64


def episode_origin(ep: Episode) -> float:
    """Host time 0 of an episode's view: its start, else its first row."""
    start = ep.meta.get("start_host_time")
    if start is not None:
        return float(start)
    firsts = [float(rows["host_time"][0]) for rows in ep.streams.values() if rows.size]
    return min(firsts, default=0.0)


def view_episode(rec: rr.RecordingStream, ep: Episode, *, kinematics: HandKinematics | None = None) -> dict[str, int]:
    """Sends every stream of `ep`; returns the rows (frames) sent per stream."""
    lg = ViewLogger(rec, origin=episode_origin(ep), kinematics=kinematics)
    js, sl, ac = ep.stream(JOINT_STATE), ep.stream(SLIDERS), ep.actions
    lg.joint_states(
        js["host_time"], js["mcu_time_us"], js["position_um"] / 1000.0, js["target_um"] / 1000.0, js["fault_flags"]
    )
    lg.sliders(sl["host_time"], sl["mcu_time_us"], sl["joint_um"] / 1000.0)
    lg.actions(ac["host_time"], np.asarray(ac["target_um"], dtype=np.float64) / 1000.0)
    sent = {JOINT_STATE.name: js.size, SLIDERS.name: sl.size, "actions": ac.size}
    for name, store in ep.cameras.items():
        for start in range(0, len(store), FRAMES_PER_BATCH):
            idx = range(start, min(start + FRAMES_PER_BATCH, len(store)))
            lg.images(name, store.capture_time[idx.start : idx.stop], [store.jpeg(i) for i in idx])
        sent[camera_stream(name)] = len(store)
    rec.flush()
    return sent
