"""One observation of the rig (joint state + camera frames, with their ages), and its
conversion to the policy's input exactly as the dataset prepares training items."""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt
import torch

from tilde_policy.data.augment import center_crop
from tilde_policy.data.dataset import STATE_KEY
from tilde_policy.runner.loaded import LoadedPolicy
from tilde_sdk.clients.deltahand import DeltaHand
from tilde_sdk.dataset import resize_frame
from tilde_sdk.protocol import messages as m
from tilde_sdk.recorder.sources import FrameLike


class LatestFrames(Protocol):
    """What a runner needs of a camera: its newest frame (tilde_sdk.camera.Camera has it)."""

    def latest(self) -> FrameLike | None: ...


@dataclass(frozen=True)
class Observation:
    host_time: float  # when it was taken (time.monotonic)
    state_mm: npt.NDArray[np.float64]  # (12,) measured joint positions
    state_age_s: float
    images: Mapping[str, npt.NDArray[np.uint8]]  # camera -> (H, W, 3) RGB as captured
    frame_ages_s: Mapping[str, float]


@dataclass(frozen=True)
class Stale:
    """Why an observation could not be taken."""

    reason: str  # "stale_state" | "stale_camera"
    detail: str


def take_observation(
    hand: DeltaHand,
    cameras: Mapping[str, LatestFrames],
    max_state_age_s: float,
    max_frame_age_s: float,
    now: float | None = None,
) -> Observation | Stale:
    now = time.monotonic() if now is None else now
    rec = hand.latest_received(m.JointState)
    if rec is None:
        return Stale("stale_state", "no JOINT_STATE received yet")
    state_age = now - rec.host_time
    if state_age > max_state_age_s:
        return Stale(
            "stale_state", f"JOINT_STATE is {state_age * 1e3:.0f} ms old (limit {max_state_age_s * 1e3:.0f} ms)"
        )
    msg = rec.message
    assert isinstance(msg, m.JointState)
    images: dict[str, npt.NDArray[np.uint8]] = {}
    ages: dict[str, float] = {}
    for name, cam in cameras.items():
        frame = cam.latest()
        if frame is None:
            return Stale("stale_camera", f"camera {name!r} has no frame yet")
        age = now - frame.capture_time
        if age > max_frame_age_s:
            return Stale(
                "stale_camera",
                f"camera {name!r}: frame is {age * 1e3:.0f} ms old (limit {max_frame_age_s * 1e3:.0f} ms)",
            )
        images[name], ages[name] = frame.image, age
    return Observation(now, np.asarray(msg.position_um, dtype=np.float64) / 1000.0, state_age, images, ages)


def policy_input(history: Sequence[Observation], lp: LoadedPolicy, device: torch.device) -> dict[str, torch.Tensor]:
    """The last n_obs_steps observations as a batch of one: state normalised, images resized to
    the buffer's frame size, scaled to [0, 1] and centre-cropped (the dataset's eval path)."""
    cfg = lp.policy.config
    steps = list(history)[-cfg.n_obs_steps :]
    if len(steps) != cfg.n_obs_steps:
        raise ValueError(f"need {cfg.n_obs_steps} observations, got {len(steps)}")
    state = torch.from_numpy(np.stack([o.state_mm for o in steps]).astype(np.float32))
    obs = {STATE_KEY: lp.normalizer.normalize(STATE_KEY, state).unsqueeze(0).to(device)}
    for cam in cfg.cameras:
        frames = np.stack([resize_frame(o.images[cam], lp.frame_sizes[cam]) for o in steps])
        img = torch.from_numpy(np.ascontiguousarray(frames)).permute(0, 3, 1, 2).to(torch.float32) / 255.0
        obs["img_" + cam] = center_crop(img, cfg.image_size).contiguous().unsqueeze(0).to(device)
    return obs
