"""tilde_policy: diffusion policies (and BC/IBC baselines) trained on Tilde demonstrations.

Configuration (`config/`) is kept apart from modelling (`models/`), as in LeRobot; data
comes from the SDK's zarr replay buffer (`tilde_sdk.dataset.ReplayBuffer`).
"""

import os

# OpenMP threads sleep at barriers instead of spinning, so a core shared with other work is not
# taken from it (tilde_policy.threads). libgomp reads this once, when torch loads it: set here,
# before any module of this package imports torch; a user's own setting wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

__version__ = "0.1.0"
