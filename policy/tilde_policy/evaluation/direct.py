"""The world driven without boards: demonstrations and closed-loop rollouts in simulated time.

The evaluation suite trains and scores hundreds of policies, which the real-time virtual rig cannot
do in hours on two cores. Here the same world, expert, dataset layout, normaliser and preprocessing
are used, but the DeltaHand is an actuator model (each joint moves toward its target at
`joint_speed_mm_s`, the virtual DeltaHand's measured slew) and time is the world's own, so a
6 s episode takes about a second. What it leaves out: the boards' PID transients, serial latency and
the runner's asynchronous inference (a chunk is computed with the world paused). `make demo` runs
the real pipeline; docs/results.md says which figures come from which.

    demos = record_direct(world, BlockSlideExpert, n=40, seed=0, out=Path("demos.zarr"))
    result = rollout(load_policy(ckpt), world, seed=100_000)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np
import numpy.typing as npt
import torch

from tilde_policy.runner import LoadedPolicy
from tilde_policy.runner.chunk import ActionChunk
from tilde_policy.runner.inference import infer_actions
from tilde_policy.runner.observation import Observation
from tilde_sdk.dataset import resize_frame, write_replay_buffer
from tilde_sdk.hand.limits import DEFAULT_LIMITS_MM
from tilde_sdk.world import InHandCamera, World

F64 = npt.NDArray[np.float64]
U8 = npt.NDArray[np.uint8]
CAMERA = "in_hand"


class Expert(Protocol):
    def joints(self, t: float) -> F64: ...


ExpertFactory = Callable[[World, np.random.Generator, F64], Expert]  # (world, rng, start joints) -> expert


@dataclass(frozen=True)
class DirectConfig:
    control_hz: float = 40.0  # actuator and physics ticks
    rate_hz: float = 20.0  # the dataset's rate, as the recordings' build
    joint_speed_mm_s: float = 28.0  # the virtual DeltaHand's slew toward a target
    episode_time_s: float = 6.0
    image_size: tuple[int, int] = (48, 64)  # stored frames (h, w)
    joint_noise_mm: float = 0.0  # measurement noise on the recorded/observed state

    def __post_init__(self) -> None:
        ticks = self.control_hz / self.rate_hz
        if abs(ticks - round(ticks)) > 1e-9 or ticks < 1:
            raise ValueError(f"control_hz {self.control_hz} must be a whole multiple of rate_hz {self.rate_hz}")
        if self.joint_speed_mm_s <= 0 or self.episode_time_s <= 0:
            raise ValueError("joint_speed_mm_s and episode_time_s must be > 0")


class Actuators:
    """Twelve joints, each slewing toward its target at a bounded speed (mm, mm/s), the target
    clipped to the board's limits as the firmware clips it (default: the stock board's)."""

    def __init__(
        self, start_mm: npt.ArrayLike, speed_mm_s: float, limits_mm: tuple[float, float] = DEFAULT_LIMITS_MM
    ) -> None:
        self.position: F64 = np.array(start_mm, dtype=np.float64).reshape(12)
        self.speed, self.limits = speed_mm_s, limits_mm

    def step(self, target_mm: npt.ArrayLike, dt: float) -> F64:
        """Move toward the (clipped) target for `dt` s."""
        lim = self.speed * dt
        want = np.clip(np.asarray(target_mm, dtype=np.float64), *self.limits)
        self.position += np.clip(want - self.position, -lim, lim)
        return self.position


@dataclass
class DirectDemos:
    path: Path
    success: list[bool]
    steps: int
    kept: int


def record_direct(
    world: World,
    expert: ExpertFactory,
    n: int,
    seed: int,
    out: Path,
    rest_mm: F64,
    config: DirectConfig | None = None,
    keep_failed: bool = False,
    on_episode: Callable[[int, bool], None] | None = None,
) -> DirectDemos:
    """`n` expert episodes (world reset from seed + i each) -> a replay buffer at `out` with state,
    action (the expert's joint command: the TeleHand's sliders in the rig) and img_in_hand.
    Failed episodes are set aside unless `keep_failed` (filtered behaviour cloning, as world_demo)."""
    c = config if config is not None else DirectConfig()
    cam = InHandCamera(world)
    dt, every = 1.0 / c.control_hz, round(c.control_hz / c.rate_hz)
    episodes, metas, success = [], [], []
    try:
        for i in range(n):
            rng = np.random.default_rng(seed + i)
            world.reset(rng, joints_mm=rest_mm)
            ex = expert(world, rng, rest_mm.copy())
            act = Actuators(rest_mm, c.joint_speed_mm_s)
            noise = np.random.default_rng(seed + i + 7_777_777)
            cols: dict[str, list[npt.NDArray[np.generic]]] = {"state": [], "action": [], "img_" + CAMERA: []}
            for k in range(round(c.episode_time_s * c.control_hz)):
                want = np.asarray(ex.joints(k * dt), dtype=np.float64)
                if k % every == 0:
                    cols["state"].append((act.position + noise.normal(0.0, c.joint_noise_mm, 12)).astype(np.float32))
                    cols["action"].append(want.astype(np.float32))
                    cols["img_" + CAMERA].append(resize_frame(cam.render(), c.image_size))
                world.set_joints(act.step(want, dt))
                world.step(dt)
            ok = world.success()
            success.append(ok)
            if on_episode is not None:
                on_episode(i, ok)
            if ok or keep_failed:
                episodes.append({k: np.stack(v) for k, v in cols.items()})
                metas.append({"episode_index": i, "seed": seed + i, "expert_success": ok})
    finally:
        cam.close()
    if not episodes:
        raise RuntimeError(f"none of the {n} expert episodes succeeded; nothing to train on")
    rep = write_replay_buffer(out, episodes, c.rate_hz, metas, overwrite=True)
    return DirectDemos(out, success, rep.steps, len(episodes))


@dataclass
class Rollout:
    seed: int
    success: bool
    first_success_s: float | None
    info: dict[str, float]
    frames: list[U8] = field(default_factory=list)
    # DAgger: the expert's correction from the takeover on (state, action, img_in_hand at rate_hz),
    # None when there was no takeover (the policy had succeeded by then, or none was asked for).
    correction: dict[str, npt.NDArray[np.generic]] | None = None
    correction_success: bool = False


def rollout(
    lp: LoadedPolicy,
    world: World,
    seed: int,
    rest_mm: F64,
    duration_s: float = 6.0,
    config: DirectConfig | None = None,
    perturb_mm: float = 0.0,
    keep_frames: bool = False,
    generator_seed: int = 0,
    takeover_s: float | None = None,
    expert: ExpertFactory | None = None,
) -> Rollout:
    """One closed-loop episode: reset from `seed`, then the policy drives the actuators. A chunk is
    asked for every n_action_steps policy steps, from the latest n_obs_steps observations (one per
    policy step, state + camera), and its targets are interpolated between steps like the runner's.
    `perturb_mm` moves each joint of the start pose by up to that much (robustness study).
    DAgger (`takeover_s` and `expert`): a simulated person watches; if the task has not succeeded by
    `takeover_s` they take over, the expert drives from the hand's pose then on, and what it does is
    recorded as a correction (the rollout's success is then the correction's)."""
    c = config if config is not None else DirectConfig()
    rng = np.random.default_rng(seed)
    start = np.asarray(rest_mm, dtype=np.float64).copy()
    if perturb_mm > 0:
        start = start + np.random.default_rng(seed + 55_555).uniform(-perturb_mm, perturb_mm, 12)
    world.reset(rng, joints_mm=start)
    cam = InHandCamera(world) if lp.cameras else None
    pcfg = lp.policy.config
    dt, step_s = 1.0 / c.control_hz, lp.step_s
    per_step = round(step_s * c.control_hz)
    act = Actuators(start, c.joint_speed_mm_s)
    gen = torch.Generator().manual_seed(generator_seed)
    noise = np.random.default_rng(seed + 7_777_777)
    history: list[Observation] = []
    chunk: ActionChunk | None = None
    first: float | None = None
    frames: list[U8] = []
    every = round(c.control_hz / c.rate_hz)
    person: Expert | None = None
    t_take = 0.0
    cols: dict[str, list[npt.NDArray[np.generic]]] = {"state": [], "action": [], "img_" + CAMERA: []}
    try:
        n_ticks = round(duration_s * c.control_hz)
        for k in range(n_ticks):
            t = k * dt
            if person is None and takeover_s is not None and expert is not None and t >= takeover_s:
                if first is not None:
                    break  # solved before the person would step in: nothing to correct
                person, t_take = expert(world, np.random.default_rng(seed + 99_999), act.position.copy()), t
                cam = cam if cam is not None else InHandCamera(world)
            if person is not None:
                want = np.asarray(person.joints(t - t_take), dtype=np.float64)
                if (k - round(t_take * c.control_hz)) % every == 0:
                    cols["state"].append((act.position + noise.normal(0.0, c.joint_noise_mm, 12)).astype(np.float32))
                    cols["action"].append(want.astype(np.float32))
                    assert cam is not None
                    cols["img_" + CAMERA].append(resize_frame(cam.render(), c.image_size))
                world.set_joints(act.step(want, dt))
                world.step(dt)
                continue
            if k % per_step == 0:
                g = k // per_step
                image = cam.render() if cam is not None else None
                if keep_frames and image is not None:
                    frames.append(image)
                state = act.position + noise.normal(0.0, c.joint_noise_mm, 12)
                images = {CAMERA: image} if image is not None else {}
                history = [*history, Observation(t, state, 0.0, images, dict.fromkeys(images, 0.0))]
                history = history[-pcfg.n_obs_steps :]
                while len(history) < pcfg.n_obs_steps:  # the first step: repeat it, as the runner does
                    history.insert(0, history[0])
                if chunk is None or g >= chunk.index + pcfg.n_action_steps:
                    actions = infer_actions(lp, history, torch.device("cpu"), gen)
                    chunk = ActionChunk(g, t, step_s, actions, t, t)
            assert chunk is not None
            world.set_joints(act.step(chunk.at(t), dt))
            world.step(dt)
            if first is None and world.success():
                first = t + dt
        info = world.task.info() if world.task else {}
        if person is None:
            return Rollout(seed, world.success(), first, info, frames)
        correction = {key: np.stack(v) for key, v in cols.items()}
        return Rollout(seed, world.success(), first, info, frames, correction, world.success())
    finally:
        if cam is not None:
            cam.close()


__all__ = ["Actuators", "DirectConfig", "DirectDemos", "Rollout", "record_direct", "rollout"]
