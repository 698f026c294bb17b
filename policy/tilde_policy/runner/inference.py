"""Inference off the control thread: one request at a time, the latest result picked up
by the control loop, so the hand never waits for the model."""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import torch

from tilde_policy.data.dataset import ACTION_KEY
from tilde_policy.models.modeling_diffusion import DiffusionPolicy
from tilde_policy.runner.chunk import ActionChunk
from tilde_policy.runner.loaded import LoadedPolicy
from tilde_policy.runner.observation import Observation, policy_input
from tilde_policy.threads import apply_cpu_threads


def infer_actions(
    lp: LoadedPolicy,
    history: Sequence[Observation],
    device: torch.device,
    generator: torch.Generator | None = None,
    num_inference_steps: int | None = None,
) -> npt.NDArray[np.float64]:
    """(horizon - n_obs_steps + 1, 12) mm: the actions from the latest observation's step on."""
    obs = policy_input(history, lp, device)
    with torch.no_grad():
        if isinstance(lp.policy, DiffusionPolicy):
            pred = lp.policy.predict_action(obs, generator, num_inference_steps=num_inference_steps)
        else:
            pred = lp.policy.predict_action(obs, generator)
    mm = lp.normalizer.unnormalize(ACTION_KEY, pred[0].to("cpu", torch.float64))
    first = lp.policy.config.n_obs_steps - 1  # action k is for observation step k; the latest is n_obs-1
    return np.asarray(mm.numpy()[first:], dtype=np.float64)


@dataclass(frozen=True)
class _Request:
    index: int
    history: tuple[Observation, ...]


class InferenceWorker:
    def __init__(
        self,
        lp: LoadedPolicy,
        device: str,
        seed: int,
        num_inference_steps: int | None,
        cpu_threads: int | str | None = None,
    ) -> None:
        self.lp = lp
        self.governor = apply_cpu_threads(cpu_threads, device)
        self.device = torch.device(device)
        self.generator = torch.Generator(device=self.device).manual_seed(seed)
        self.num_inference_steps = num_inference_steps
        self._requests: queue.Queue[_Request | None] = queue.Queue(maxsize=1)
        self._results: queue.Queue[ActionChunk | BaseException] = queue.Queue()
        self._busy = threading.Event()
        self._thread = threading.Thread(target=self._run, name="policy-inference", daemon=True)
        self._thread.start()

    @property
    def busy(self) -> bool:
        return self._busy.is_set()

    def submit(self, index: int, history: Sequence[Observation]) -> bool:
        """Queues an inference for the observation history; False (nothing queued) while busy."""
        if self._busy.is_set():
            return False
        self._busy.set()
        self._requests.put(_Request(index, tuple(history)))
        return True

    def poll(self, timeout: float | None = None) -> ActionChunk | None:
        """A finished chunk, if any (waits up to `timeout`). Re-raises an inference error."""
        try:
            out = self._results.get(timeout=timeout) if timeout else self._results.get_nowait()
        except queue.Empty:
            return None
        if isinstance(out, BaseException):
            raise out
        return out

    def _run(self) -> None:
        while True:
            req = self._requests.get()
            if req is None:
                return
            try:
                if self.governor is not None:
                    self.governor.tick()  # measures only every 10 s
                actions = infer_actions(self.lp, req.history, self.device, self.generator, self.num_inference_steps)
                latest = req.history[-1]
                chunk = ActionChunk(
                    req.index, latest.host_time, self.lp.step_s, actions, latest.host_time, time.monotonic()
                )
                self._results.put(chunk)
            except BaseException as exc:  # handed to the control loop, which stops the hand
                self._results.put(exc)
            finally:
                self._busy.clear()

    def close(self, timeout: float = 5.0) -> None:
        try:
            self._requests.put_nowait(None)
        except queue.Full:  # a request is waiting: the worker picks it, then the None below
            self._requests.put(None, timeout=timeout)
        self._thread.join(timeout=timeout)
