"""DDPM noise schedule for training, with DDPM (ancestral) and DDIM sampling steps.

Matches diffusers' DDPMScheduler (fixed_small variance) and DDIMScheduler ("leading" spacing,
set_alpha_to_one) for epsilon or sample prediction with optional clipping of the predicted x0.
"""

from __future__ import annotations

import math

import torch


def make_betas(num_timesteps: int, schedule: str, beta_start: float = 1e-4, beta_end: float = 0.02) -> torch.Tensor:
    if schedule == "linear":
        return torch.linspace(beta_start, beta_end, num_timesteps, dtype=torch.float64)
    if schedule == "squaredcos_cap_v2":

        def alpha_bar(t: float) -> float:
            return math.cos((t + 0.008) / 1.008 * math.pi / 2) ** 2

        betas = [
            min(1.0 - alpha_bar((i + 1) / num_timesteps) / alpha_bar(i / num_timesteps), 0.999)
            for i in range(num_timesteps)
        ]
        return torch.tensor(betas, dtype=torch.float64)
    raise ValueError(f"unknown beta schedule {schedule!r}")


class NoiseScheduler:
    def __init__(
        self,
        num_train_timesteps: int = 100,
        beta_schedule: str = "squaredcos_cap_v2",
        beta_start: float = 1e-4,
        beta_end: float = 0.02,
        clip_sample: bool = True,
        clip_sample_range: float = 1.0,
        prediction_type: str = "epsilon",
    ) -> None:
        if prediction_type not in ("epsilon", "sample"):
            raise ValueError(f"prediction_type must be 'epsilon' or 'sample', got {prediction_type!r}")
        self.num_train_timesteps = num_train_timesteps
        self.betas = make_betas(num_train_timesteps, beta_schedule, beta_start, beta_end)
        self.alphas = 1.0 - self.betas
        self.alphas_cumprod = torch.cumprod(self.alphas, dim=0)  # float64
        self.clip_sample = clip_sample
        self.clip_sample_range = clip_sample_range
        self.prediction_type = prediction_type

    def add_noise(self, x0: torch.Tensor, noise: torch.Tensor, timesteps: torch.Tensor) -> torch.Tensor:
        """q(x_t | x_0) = sqrt(abar_t) x0 + sqrt(1 - abar_t) noise; timesteps (B,) int."""
        abar = self.alphas_cumprod.to(x0.device)[timesteps.long()].to(x0.dtype)
        shape = (-1,) + (1,) * (x0.dim() - 1)
        return abar.sqrt().view(shape) * x0 + (1.0 - abar).sqrt().view(shape) * noise

    def timesteps(self, num_inference_steps: int) -> list[int]:
        """Descending timesteps with 'leading' spacing, e.g. 100/10 -> 90, 80, ..., 0."""
        if not 1 <= num_inference_steps <= self.num_train_timesteps:
            n = self.num_train_timesteps
            raise ValueError(f"num_inference_steps must be in [1, {n}], got {num_inference_steps}")
        ratio = self.num_train_timesteps // num_inference_steps
        return [i * ratio for i in reversed(range(num_inference_steps))]

    def _abar(self, t: int) -> float:
        return float(self.alphas_cumprod[t]) if t >= 0 else 1.0

    def _x0_eps(self, model_output: torch.Tensor, t: int, sample: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        abar = self._abar(t)
        if self.prediction_type == "epsilon":
            eps = model_output
            x0 = (sample - math.sqrt(1.0 - abar) * eps) / math.sqrt(abar)
        else:
            x0 = model_output
            eps = (sample - math.sqrt(abar) * x0) / math.sqrt(1.0 - abar)
        if self.clip_sample:
            x0 = x0.clamp(-self.clip_sample_range, self.clip_sample_range)
        return x0, eps

    def x0_eps_batched(
        self, model_output: torch.Tensor, timesteps: torch.Tensor, sample: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """`_x0_eps` with one timestep per sample ((B,) int, each >= 0), for training-time solver steps."""
        abar = self.alphas_cumprod.to(sample.device)[timesteps.long()].to(sample.dtype)
        shape = (-1,) + (1,) * (sample.dim() - 1)
        a, b = abar.sqrt().view(shape), (1.0 - abar).sqrt().view(shape)
        if self.prediction_type == "epsilon":
            eps, x0 = model_output, (sample - b * model_output) / a
        else:
            x0, eps = model_output, (sample - a * model_output) / b
        if self.clip_sample:
            x0 = x0.clamp(-self.clip_sample_range, self.clip_sample_range)
        return x0, eps

    def ddpm_step(
        self,
        model_output: torch.Tensor,
        t: int,
        sample: torch.Tensor,
        num_inference_steps: int | None = None,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """One ancestral step x_t -> x_{t-k} (k = train/inference steps), posterior mean + fixed_small noise."""
        n = num_inference_steps or self.num_train_timesteps
        prev_t = t - self.num_train_timesteps // n
        abar_t, abar_prev = self._abar(t), self._abar(prev_t)
        alpha_t = abar_t / abar_prev
        beta_t = 1.0 - alpha_t
        x0, _ = self._x0_eps(model_output, t, sample)
        coef_x0 = math.sqrt(abar_prev) * beta_t / (1.0 - abar_t)
        coef_xt = math.sqrt(alpha_t) * (1.0 - abar_prev) / (1.0 - abar_t)
        mean = coef_x0 * x0 + coef_xt * sample
        if t <= 0:
            return mean
        variance = max((1.0 - abar_prev) / (1.0 - abar_t) * beta_t, 1e-20)
        noise = torch.randn(sample.shape, generator=generator, device=sample.device, dtype=sample.dtype)
        return mean + math.sqrt(variance) * noise

    def ddim_step(
        self,
        model_output: torch.Tensor,
        t: int,
        sample: torch.Tensor,
        num_inference_steps: int,
        eta: float = 0.0,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """One DDIM step x_t -> x_{t-k}; eta=0 is deterministic."""
        prev_t = t - self.num_train_timesteps // num_inference_steps
        abar_t, abar_prev = self._abar(t), self._abar(prev_t)
        x0, eps = self._x0_eps(model_output, t, sample)
        variance = (1.0 - abar_prev) / (1.0 - abar_t) * (1.0 - abar_t / abar_prev)
        std = eta * math.sqrt(max(variance, 0.0))
        prev = math.sqrt(abar_prev) * x0 + math.sqrt(max(1.0 - abar_prev - std**2, 0.0)) * eps
        if std > 0.0:
            noise = torch.randn(sample.shape, generator=generator, device=sample.device, dtype=sample.dtype)
            prev = prev + std * noise
        return prev
