"""tilde_policy: diffusion policies (and BC/IBC baselines) trained on Tilde demonstrations.

Configuration (`config/`) is kept apart from modelling (`models/`), as in LeRobot; data
comes from the SDK's zarr replay buffer (`tilde_sdk.dataset.ReplayBuffer`).
"""

__version__ = "0.1.0"
