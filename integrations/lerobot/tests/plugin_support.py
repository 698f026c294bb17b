"""What the plugin tests share (their fixtures are imported by name; not a conftest.py, whose module
name mypy would see twice with sdk/tests'): a private environment (nothing from ~ or the Hub), the virtual rig
(the SDK's launcher, as `tilde sim` starts it: the real TeleHand image in simavr wired to the virtual
DeltaHand), and a runner for LeRobot's own commands."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest

from tilde_sdk.clients.telehand import Calibration, TeleHand
from tilde_sdk.sim.rig import VirtualRig

BIN = Path(sys.executable).parent
# Each command's own limit: a loaded 2-core machine runs LeRobot's start-up (~20 s) slowly.
COMMAND_TIMEOUT_S = 300


@pytest.fixture(scope="session")
def private_env(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """Every folder the SDK and LeRobot write to, in a temporary one; set for subprocesses too."""
    root = tmp_path_factory.mktemp("plugins")
    env = {
        "HF_LEROBOT_HOME": str(root / "hf_home"),
        "HF_HUB_OFFLINE": "1",
        "WANDB_MODE": "disabled",
        "TILDE_REGISTRY_DIR": str(root / "registry"),
        "TILDE_CONFIG_DIR": str(root / "config_copies"),
        "TILDE_CALIBRATION_DIR": str(root / "calibration"),
        "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
    }
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    (root / "registry").mkdir()
    yield root
    for k, v in old.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


@pytest.fixture(scope="module")
def rig(private_env: Path) -> Iterator[VirtualRig]:
    """The virtual rig with its TeleHand calibrated (as `tilde calibrate` leaves a real one); the
    DeltaHand on its defaults, so the robot's calibrate() runs."""
    with VirtualRig(workdir=private_env / f"rig-{time.monotonic_ns()}") as r:
        with TeleHand(r.telehand_port) as tele:
            tele.write_calibration(Calibration.defaults(), save=True)
        yield r


def pose(centre_mm: float = 10.0, spread_mm: float = 1.5) -> list[float]:
    """12 distinct joint values around `centre_mm`, so a swapped joint shows."""
    return [centre_mm + spread_mm * (j / 5.5 - 1.0) for j in range(12)]


def hand_joints_mm(rig: VirtualRig) -> npt.NDArray[np.float64]:
    """The virtual DeltaHand's joints from its simulator (not its host link, which LeRobot holds)."""
    return np.asarray(rig.deltahand_sim.positions_um(), dtype=np.float64) / 1000.0


def run_lerobot(
    command: str, args: Sequence[str], *, timeout: float = COMMAND_TIMEOUT_S, log: Path | None = None
) -> str:
    """Runs one of LeRobot's console scripts (or `-m module`); returns stdout+stderr, failing with its tail."""
    argv = [sys.executable, "-m", command[3:]] if command.startswith("-m ") else [str(BIN / command)]
    proc = subprocess.run(
        [*argv, *args], capture_output=True, text=True, timeout=timeout, env=dict(os.environ), stdin=subprocess.DEVNULL
    )
    out = proc.stdout + proc.stderr
    if log is not None:
        log.write_text(out)
    assert proc.returncode == 0, f"{command} exited {proc.returncode}:\n{tail(out)}"
    return out


def tail(text: str, lines: int = 60) -> str:
    """The last lines without torchcodec's long FFmpeg-loading warning."""
    kept = [ln for ln in text.splitlines() if "torchcodec" not in ln and "FFmpeg" not in ln]
    return "\n".join(kept[-lines:])
