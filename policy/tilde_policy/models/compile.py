"""A policy compiled for inference: torch.compile (inductor) of each of its networks with the weights
frozen into the graph, which on a CPU prepacks the convolutions for oneDNN.

Measured on 2 CPU cores (bench/policy.py, 2026-12-25): the paper's ResNet18-GN encoder at 216x288
62 -> 35 ms, its U-Net [512, 1024, 2048] 195 -> 183 ms (memory bound: 1 GB of weights per pass);
compiling takes ~100 s there. Inference only: the compiled modules treat the weights as constants
(training them, or loading other weights afterwards, is not seen)."""

from __future__ import annotations

import torch
import torch._inductor.config as inductor_config
from torch import nn


def compile_for_inference(policy: nn.Module) -> nn.Module:
    """`policy` with each child network replaced by its compiled form, in place (also returned). The
    first call of each compiles it (say by `tilde_policy.runner.warm_up`); later calls with the same
    shapes reuse it."""
    inductor_config.freezing = True  # process-wide: every later torch.compile freezes its weights too
    policy.eval()
    for name, child in list(policy.named_children()):
        if next(child.parameters(), None) is not None:
            setattr(policy, name, torch.compile(child))
    return policy
