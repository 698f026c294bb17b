"""A few-step policy distilled from a Diffusion Policy teacher by consistency distillation.

The student is the teacher's network (same encoder and U-Net, initialised from its weights) read as
a consistency function f(x_t, t) -> x0 (Song et al. 2023; in the DDPM parametrisation of LCM, Luo et
al. 2023; for policies, Prasad et al. 2024, Consistency Policy): any point of the teacher's DDIM
trajectory maps to the trajectory's end, so one network pass from pure noise gives an action chunk.

Training (`compute_loss`, with a teacher set by `set_teacher`): on the teacher's DDIM grid
(t_n = n k, n = 0..N-1, k = T // N), a training chunk is noised to t_n (pure noise at the top grid
point, where every sampler starts), the frozen teacher takes one DDIM step to t_n - k, and the student
at t_n is pulled towards its own stop-gradient output at t_n - k (or the teacher's x0 below the grid:
the boundary f(x, clean) = x). The target is the student itself, not an EMA copy (iCT, Song and
Dhariwal 2023: the EMA target is not needed and biases the fixed point). The teacher is held outside
the module tree: not in state_dict, not trained, shared by copies (the training loop's EMA copy).
"""

from __future__ import annotations

import copy
from typing import Any, cast

import torch
import torch.nn.functional as F

from tilde_policy.config.configuration_models import ConsistencyConfig
from tilde_policy.models.modeling_diffusion import DiffusionPolicy


class _Frozen:
    """A module kept out of the parent's parameters, state_dict and deep copies."""

    def __init__(self, module: DiffusionPolicy) -> None:
        self.module = module

    def __deepcopy__(self, memo: dict[int, Any]) -> _Frozen:
        return self


class ConsistencyPolicy(DiffusionPolicy):
    config: ConsistencyConfig

    def __init__(self, config: ConsistencyConfig) -> None:
        super().__init__(config)
        self._teacher: _Frozen | None = None
        self._target: _Frozen | None = None  # the EMA target network (target_ema > 0)

    # ------------------------------------------------------------------------------------- the grid

    @property
    def grid_step(self) -> int:
        """k: train timesteps between neighbouring grid points."""
        return self.config.num_train_timesteps // self.config.grid_steps

    @property
    def top_timestep(self) -> int:
        return (self.config.grid_steps - 1) * self.grid_step

    def sampling_timesteps(self, steps: int | None = None) -> list[int]:
        """The grid points a `steps`-step sample visits, from the top: 1 -> [90], 2 -> [90, 40] (T 100, N 10)."""
        n = self.config.num_inference_steps if steps is None else steps
        if not 1 <= n <= self.config.grid_steps:
            raise ValueError(f"consistency sampling steps must be in [1, {self.config.grid_steps}], got {n}")
        top = self.config.grid_steps - 1
        return [int(top - i * (top + 1) // n) * self.grid_step for i in range(n)]

    def _scalings(self, timesteps: torch.Tensor, dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor]:
        # tau = t + 1: tau 0 is the clean end (the teacher's last DDIM step lands there).
        tau = (timesteps.to(torch.float64) + 1.0) * self.config.timestep_scaling
        sd2 = self.config.sigma_data**2
        c_skip = sd2 / (tau**2 + sd2)
        c_out = tau / torch.sqrt(tau**2 + sd2)
        return c_skip.to(dtype).view(-1, 1, 1), c_out.to(dtype).view(-1, 1, 1)

    def consistency(self, x: torch.Tensor, timesteps: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        """f(x, t): the trajectory's clean end, (B, horizon, action_dim); timesteps (B,) int >= 0."""
        x0, _ = self.noise_scheduler.x0_eps_batched(self.unet(x, timesteps, cond), timesteps, x)
        c_skip, c_out = self._scalings(timesteps, x.dtype)
        out = c_skip * x + c_out * x0
        if self.config.clip_sample:
            out = out.clamp(-self.config.clip_sample_range, self.config.clip_sample_range)
        return out

    # ------------------------------------------------------------------------------------- training

    def set_teacher(self, teacher: DiffusionPolicy) -> None:
        """The frozen DDIM teacher `compute_loss` distils (same U-Net shape and noise schedule)."""
        t, s = teacher.config, self.config
        for name in ("num_train_timesteps", "beta_schedule", "prediction_type", "horizon", "action_dim", "clip_sample"):
            if getattr(t, name) != getattr(s, name):
                raise ValueError(f"teacher and student differ in {name}: {getattr(t, name)!r} vs {getattr(s, name)!r}")
        teacher.eval()
        for p in teacher.parameters():
            p.requires_grad_(False)
        self._teacher = _Frozen(teacher)
        if self.config.target_ema > 0:
            target = copy.deepcopy(self)
            target._teacher = target._target = None
            target.eval()
            for p in target.parameters():
                p.requires_grad_(False)
            self._target = _Frozen(target)

    @torch.no_grad()
    def _update_target(self) -> ConsistencyPolicy:
        if self._target is None:
            return self
        target = cast(ConsistencyPolicy, self._target.module)
        target.to(next(self.parameters()).device)
        if self.training:
            mu = self.config.target_ema
            for pt, ps in zip(target.parameters(), self.parameters(), strict=True):
                pt.mul_(mu).add_(ps.detach(), alpha=1.0 - mu)
        return target

    @property
    def teacher(self) -> DiffusionPolicy | None:
        return None if self._teacher is None else self._teacher.module

    def compute_loss(self, batch: dict[str, torch.Tensor | dict[str, torch.Tensor]]) -> torch.Tensor:
        teacher = self.teacher
        if teacher is None:
            raise RuntimeError("ConsistencyPolicy.compute_loss needs a teacher: call set_teacher(dp_policy) first")
        obs, action = self.split_batch(batch, self.config)
        b, k, sched = action.shape[0], self.grid_step, self.noise_scheduler
        n = torch.randint(0, self.config.grid_steps, (b,), device=action.device)
        t, t_prev = n * k, n * k - k
        noise = torch.randn_like(action)
        x_t = sched.add_noise(action, noise, t)
        top = (n == self.config.grid_steps - 1).view(-1, 1, 1)
        x_t = torch.where(top, noise, x_t)
        cond = self.encoder(obs)
        target_net = self._update_target()
        with torch.no_grad():
            teacher.to(action.device)
            target_cond = cond.detach() if target_net is self else target_net.encoder(obs)
            out = teacher.unet(x_t, t, teacher.encoder(obs))
            x0, eps = sched.x0_eps_batched(out, t, x_t)
            # the deterministic DDIM point one grid step down; below the grid the target is x0 itself
            below = t_prev.clamp(min=0)
            x_prev = sched.add_noise(x0, eps, below)
            clean = (t_prev < 0).view(-1, 1, 1)
            target = torch.where(clean, x0, target_net.consistency(x_prev, below, target_cond))
        return F.mse_loss(self.consistency(x_t, t, cond), target)

    # ------------------------------------------------------------------------------------- sampling

    def predict_action(
        self,
        obs: dict[str, torch.Tensor],
        generator: torch.Generator | None = None,
        num_inference_steps: int | None = None,
        use_ddpm: bool | None = None,
    ) -> torch.Tensor:
        """(B, horizon, action_dim) in `num_inference_steps` network passes (default the config's: 1);
        after each pass but the last the chunk is noised again to the next grid point."""
        if use_ddpm:
            raise ValueError("a consistency policy has no DDPM sampler")
        with torch.no_grad():
            cond = self.encoder(obs)
            shape = (cond.shape[0], self.config.horizon, self.config.action_dim)
            x = torch.randn(shape, generator=generator, device=cond.device, dtype=cond.dtype)
            steps = self.sampling_timesteps(num_inference_steps)
            out = x
            for i, t in enumerate(steps):
                tt = torch.full((shape[0],), t, device=cond.device, dtype=torch.long)
                if i > 0:
                    z = torch.randn(shape, generator=generator, device=cond.device, dtype=cond.dtype)
                    x = self.noise_scheduler.add_noise(out, z, tt)
                out = self.consistency(x, tt, cond)
        return out
