"""Crash safety: the recording process killed with SIGKILL, and the board vanishing.

The kill test runs this file as a child program (`python test_recorder_crash.py child
...`): it records from the virtual DeltaHand (started here, so it outlives the
child) and a fake camera, and logs host actions at 20 Hz, a rate so low that
unflushed buffers would hold seconds of them.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from test_recorder import FakeCamera, read_stripes

from tilde_sdk.link.device import Device
from tilde_sdk.recorder import (
    JOINT_STATE,
    RecordingSession,
    SessionConfig,
    SessionStatus,
    WriterConfig,
    list_episodes,
    load_episode,
)
from tilde_sdk.sim import VirtualDeltaHand

FLUSH_S = 0.2
ACTION_HZ = 20.0


def child(root: Path, port: str) -> None:
    """Records one long episode until killed."""
    cam = FakeCamera("wrist", 30.0)
    with Device(port, timeout=1.0) as dev:
        dev.sync_clock(8)
        config = SessionConfig(
            root, "crash", num_episodes=1, episode_time_s=600.0, writer=WriterConfig(flush_interval_s=FLUSH_S)
        )

        def ready(s: SessionStatus) -> None:
            if s.event == "started":
                print("RECORDING", flush=True)

        session = RecordingSession(config, deltahand=dev, cameras=[cam], on_status=ready)

        def relay() -> None:
            n = 0
            while True:
                session.log_action(np.full(12, float(n)))
                n += 1
                time.sleep(1.0 / ACTION_HZ)

        threading.Thread(target=relay, daemon=True).start()
        session.run()


def _last_second(times: np.ndarray, t_kill: float) -> int:
    return int(np.count_nonzero((times > t_kill - 1.0) & (times <= t_kill)))


def test_kill_9_mid_episode_keeps_everything_flushed(tmp_path: Path) -> None:
    root = tmp_path / "rec"
    with VirtualDeltaHand(mode="realtime") as hand:
        proc = subprocess.Popen(
            [sys.executable, __file__, "child", str(root), hand.host], stdout=subprocess.PIPE, text=True
        )
        try:
            assert proc.stdout is not None
            line = proc.stdout.readline()
            assert line.strip() == "RECORDING", f"child said {line!r}"
            time.sleep(2.5)
            t_kill = time.monotonic()  # CLOCK_MONOTONIC: the same clock in both processes
            os.kill(proc.pid, signal.SIGKILL)
            assert proc.wait(timeout=10) == -signal.SIGKILL
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    [path] = list_episodes(root)
    with load_episode(path) as ep:
        assert ep.complete is False and ep.meta["end_reason"] is None
        js, acts, cam = ep.stream(JOINT_STATE), ep.actions, ep.cameras["wrist"]
        start = ep.meta["start_host_time"]
        assert min(len(js), len(acts), len(cam)) > 0, "nothing reached the disk before the kill"
        # every record that loads passed its CRC; a torn one at the end was dropped
        assert np.all(np.diff(js["mcu_time_us"].astype(np.int64)) > 0)
        assert np.all(np.diff(js["host_time"]) >= 0) and js["host_time"][-1] <= t_kill
        assert np.all(np.diff(acts["target_um"][:, 0]) == 1)  # action n carries n: no gap, no garbage
        assert all(read_stripes(cam.image(i)) == cam.index[i] % 256 for i in range(len(cam)))
        for name, times, lag in (
            ("joint_state", js["host_time"], FLUSH_S + 0.3),
            ("actions", acts["host_time"], FLUSH_S + 2.0 / ACTION_HZ + 0.3),
            ("camera", cam.capture_time, FLUSH_S + 0.3),
        ):
            assert t_kill - times[-1] < lag, f"{name}: last sample {t_kill - times[-1]:.2f} s before the kill"
            # the last second before the kill holds what the rest of the episode's rate predicts,
            # less one flush period (and a margin for a loaded machine)
            rate = np.count_nonzero(times <= t_kill - 1.0) / (t_kill - 1.0 - start)
            assert _last_second(times, t_kill) >= rate * (1.0 - FLUSH_S) * 0.7, name


def test_board_killed_mid_episode_keeps_the_data_and_says_so(tmp_path: Path) -> None:
    root = tmp_path / "rec"
    events: list[SessionStatus] = []
    killed: list[float] = []
    hand = VirtualDeltaHand(mode="realtime")
    try:
        with Device(hand.host, timeout=1.0) as dev:
            config = SessionConfig(root, "vanish", num_episodes=2, episode_time_s=30.0, status_interval_s=0.05)

            def on_status(s: SessionStatus) -> None:
                events.append(s)
                if s.event == "started":

                    def kill_board() -> None:
                        time.sleep(1.0)
                        killed.append(time.monotonic())
                        hand.close()  # the board process ends: its pty closes under the reader thread

                    threading.Thread(target=kill_board, daemon=True).start()

            t0 = time.monotonic()
            result = RecordingSession(config, deltahand=dev, on_status=on_status).run()
            assert time.monotonic() - t0 < 10
    finally:
        hand.close()
    assert result.disconnected and result.saved == [] and result.error is not None
    assert result.error.startswith("disconnected: deltahand")
    gone = [s for s in events if s.event == "disconnected"]
    assert len(gone) == 1 and "kept as incomplete" in gone[0].message
    [path] = result.incomplete
    assert list_episodes(root) == [path]
    with load_episode(path) as ep:
        assert ep.complete is False and ep.meta["end_reason"].startswith("disconnected: ")
        js = ep.stream(JOINT_STATE)
        assert not any(t.bytes for t in ep.torn.values())
        assert len(js) == ep.meta["samples"]["joint_state"] > 0
        assert killed[0] - js["host_time"][-1] < 0.3, "samples up to the disconnect are kept"
        assert _last_second(js["host_time"], killed[0]) >= 0.5 * len(js) / (killed[0] - ep.meta["start_host_time"])


if __name__ == "__main__" and sys.argv[1:2] == ["child"]:
    child(Path(sys.argv[2]), sys.argv[3])
elif __name__ == "__main__":
    pytest.main([__file__, "-q"])
