"""Writes a small Tilde LeRobot v3.0 export for test_merge.py (run by the project's venv).

    python integrations/lerobot/tests/make_tilde_dataset.py OUT

Three synthetic episodes (two tasks) in the recorder's own format, the SDK's sample
episodes of sdk/tests, built at 20 Hz and exported with `export_lerobot`: the same
path a user's recording takes, without the virtual boards.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(REPO / "sdk" / "tests"))  # write_episode, the SDK tests' recording writer

from test_dataset_build import write_episode  # noqa: E402

from tilde_sdk.dataset import BuildConfig, LeRobotExportConfig, build_replay_buffer, export_lerobot  # noqa: E402

EPISODES = (("stack", 2.0), ("unstack", 1.5), ("stack", 1.0))
RATE_HZ = 20.0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", type=Path)
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        rec = Path(tmp) / "rec"
        for i, (task, duration) in enumerate(EPISODES):
            write_episode(rec, i, seed=i, duration=duration, task=task)
        build_replay_buffer(rec, Path(tmp) / "b.zarr", BuildConfig(rate_hz=RATE_HZ))
        out = export_lerobot(Path(tmp) / "b.zarr", args.out, LeRobotExportConfig(overwrite=True))
    print(out)


if __name__ == "__main__":
    main()
