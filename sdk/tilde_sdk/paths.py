"""Where the repository and its build outputs are, for the tools that run from a checkout (the
virtual boards' binaries, `tilde flash`'s platformio.ini, the main job's and the suite's outputs)."""

from __future__ import annotations

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]
BUILD_DIR = REPO_ROOT / "build"
