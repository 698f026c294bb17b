"""Trains the fast path (channels-last encoder) on a dataset one full batch and a short one long, in
its own process: torch 2.13's oneDNN convolution backward corrupts the heap when the batch size
changes, so a trainer that let the short batch through dies here (SIGSEGV or glibc's abort) instead
of inside the test run.

    python fast_short_batch.py N_SAMPLES STEPS OUT_DIR
"""

from __future__ import annotations

import sys
from typing import Any

import torch
from torch.utils.data import Dataset

from tilde_policy.config.configuration_models import DiffusionConfig
from tilde_policy.config.configuration_train import TrainConfig
from tilde_policy.models import DiffusionPolicy
from tilde_policy.train import train

H, W, BATCH = 48, 64, 64  # the main job's frames and batch (the crash needs an encoder this size)
CFG = DiffusionConfig(
    cameras=("wrist",), image_size=(H, W), n_obs_steps=1, horizon=8, n_action_steps=4, encoder_width=8,
    num_keypoints=4, encoder_stem="small", down_dims=(16, 32), step_embed_dim=16, n_groups=4, prediction_type="sample",
)  # fmt: skip


class Noise(Dataset[dict[str, Any]]):
    def __init__(self, n: int) -> None:
        g = torch.Generator().manual_seed(0)
        self.img = torch.rand(n, 1, 3, H, W, generator=g)
        self.state = torch.rand(n, 1, 12, generator=g)
        self.action = torch.rand(n, 8, 12, generator=g)

    def __len__(self) -> int:
        return len(self.img)

    def __getitem__(self, i: int) -> dict[str, Any]:
        return {"obs": {"state": self.state[i], "img_wrist": self.img[i]}, "action": self.action[i]}


def main() -> int:
    n, steps, out = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
    torch.set_num_threads(2)
    cfg = TrainConfig(steps=steps, batch_size=BATCH, fast=True, out_dir=out, checkpoint_every=steps, log_every=steps)
    result = train(DiffusionPolicy(CFG), Noise(n), cfg, policy_type="dp", progress=False)
    print("trained", result.step, "steps")
    return 0


if __name__ == "__main__":
    sys.exit(main())
