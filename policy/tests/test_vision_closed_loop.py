"""Issue #6, acceptance test 3: a closed loop that needs vision.

A synthetic camera shows a marker at a random place in finger 0's workspace; scripted demos (min-jerk
from the rest pose to IK(marker)) are recorded through the SDK on the virtual DeltaHand, built into a
replay buffer, and a compact DP is trained on them with and without the camera. Both run closed-loop
through the policy runner on markers never seen in training (support/marker_experiment.py).
Every episode starts from the same rest pose, so only the image says where to go: the DP with the
camera must bring finger 0's fingertip (FK of the measured joints) within TOLERANCE_MM = 4 mm (3-D)
of >= 80 % of the markers; the state-only DP must do clearly worse.

About 3 minutes on 2 CPU cores (recording is real time: 32 demos x 1.7 s). `pytest -s` prints the figures.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from support.marker_experiment import ExperimentSizes, run_experiment

SIZES = ExperimentSizes(n_demos=32, dp_steps=600, state_only_steps=250, n_eval=10, n_eval_state_only=6)
# The DP must reach >= 80 % (the figure). The state-only DP cannot know the marker: the best it
# can do is a demo-like move to some place in the 4..14 mm annulus, which lands within 4 mm of the
# marker about 10 % of the time (the 4 mm disc's share of the annulus). At most 40 %, and 40 points
# below the DP, keeps a lucky draw of 6 episodes from failing the test while any state-only policy
# that somehow knew the marker would fail it.
MIN_DP_SUCCESS = 0.8
MAX_STATE_ONLY_SUCCESS = 0.4
MIN_GAP = 0.4


def test_dp_reaches_the_marker_only_with_the_camera(tmp_path: Path) -> None:
    # One thread: with two, torch's OpenMP workers spin at every barrier, and on a shared 2-core host
    # (the simulator, the camera and other jobs) a training step went from 0.2 s to 2.4 s.
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        report = run_experiment(tmp_path, SIZES)
    finally:
        torch.set_num_threads(threads)
    print("\n" + "\n".join(report.lines()))
    dp, so = report.dp_eval, report.state_only_eval
    stops = {o.stop_reason for o in dp.outcomes + so.outcomes}
    assert stops == {"duration"}, f"runs stopped early: {stops}"
    assert dp.success_rate >= MIN_DP_SUCCESS, dp.summary()
    assert so.success_rate <= MAX_STATE_ONLY_SUCCESS, so.summary()
    assert so.success_rate <= dp.success_rate - MIN_GAP, (dp.summary(), so.summary())


if __name__ == "__main__":
    raise SystemExit(pytest.main(["-q", "-s", __file__]))
