"""Exponential moving average of model weights; decay 1 - (1 + step)^-power, capped (Chi et al.)."""

from __future__ import annotations

import copy

import torch
from torch import nn


class EMAModel:
    def __init__(
        self,
        model: nn.Module,
        power: float = 0.75,
        inv_gamma: float = 1.0,
        min_value: float = 0.0,
        max_value: float = 0.9999,
        update_after_step: int = 0,
        foreach: bool = False,
    ) -> None:
        self.averaged_model = copy.deepcopy(model).eval().requires_grad_(False)
        self.power = power
        self.inv_gamma = inv_gamma
        self.min_value = min_value
        self.max_value = max_value
        self.update_after_step = update_after_step
        self.optimization_step = 0
        self.decay = 0.0
        self.foreach = foreach  # one fused lerp over all weights (the training fast path)

    def get_decay(self, optimization_step: int) -> float:
        step = max(0, optimization_step - self.update_after_step - 1)
        if step <= 0:
            return 0.0
        value = 1.0 - float((1.0 + step / self.inv_gamma) ** -self.power)
        return max(self.min_value, min(value, self.max_value))

    @torch.no_grad()
    def step(self, model: nn.Module) -> None:
        """Blend ``model``'s current weights into the average (call after each optimiser step)."""
        self.decay = self.get_decay(self.optimization_step)
        pairs = list(zip(self.averaged_model.parameters(), model.parameters(), strict=True))
        if self.foreach and all(p.requires_grad and p.dtype == e.dtype for e, p in pairs):
            torch._foreach_lerp_([e for e, _ in pairs], [p.detach() for _, p in pairs], 1.0 - self.decay)
            pairs = []
        for ema_p, p in pairs:
            if p.requires_grad:
                ema_p.mul_(self.decay).add_(p.detach().to(ema_p.dtype), alpha=1.0 - self.decay)
            else:
                ema_p.copy_(p.detach())
        for ema_b, b in zip(self.averaged_model.buffers(), model.buffers(), strict=True):
            ema_b.copy_(b)
        self.optimization_step += 1
