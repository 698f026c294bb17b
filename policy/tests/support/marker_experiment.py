"""The marker-reach experiment: configs of the compact DP (with and without the camera), training on
the recorded demos, and the closed-loop evaluation through the policy runner.

Used by policy/tests/test_vision_closed_loop.py (CI sizes) and bench/policy_vision.py (larger sizes).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from tilde_policy.config.configuration_data import DataConfig
from tilde_policy.config.configuration_models import DiffusionConfig
from tilde_policy.config.configuration_runner import RunnerConfig
from tilde_policy.config.configuration_train import TrainConfig
from tilde_policy.data import make_datasets
from tilde_policy.data.in_memory import InMemoryWindows
from tilde_policy.models import make_policy
from tilde_policy.runner import LoadedPolicy, PolicyRunner, load_policy, warm_up
from tilde_policy.runner.observation import LatestFrames
from tilde_policy.train import seed_everything, train
from tilde_sdk.clients.deltahand import DeltaHand
from tilde_sdk.dataset import BuildConfig, build_replay_buffer
from tilde_sdk.sim.deltahand_sim import VirtualDeltaHand

from .marker_reach import (
    TOLERANCE_MM,
    MarkerScene,
    ReachOutcome,
    fingertip_error,
    marker_camera,
    record_demos,
    reset_hand,
)

CAMERA = "in_hand"
FRAME_SIZE = (48, 64)  # (h, w) stored in the replay buffer: 0.8 mm per px of the 38 x 51 mm view


@dataclass(frozen=True)
class ModelSizes:
    """The compact DP. prediction_type "sample" (the clean chunk, not the noise) learns this task in a few
    hundred steps; "epsilon" was still far off after 600. downsample 1 (0.05 s steps): a window spans 0.8 s, so its
    anchors (the last observed step) run up to 0.4 s before a demo's end, through the end of the move: the
    states the closed loop meets while it finishes the move and holds are all in the training windows."""

    encoder_width: int = 8
    num_keypoints: int = 16
    down_dims: tuple[int, ...] = (32, 64, 128)
    step_embed_dim: int = 32
    horizon: int = 16
    n_obs_steps: int = 2
    n_action_steps: int = 8
    downsample: int = 1
    num_inference_steps: int = 10
    prediction_type: str = "sample"


def configs(
    buffer: Path, vision: bool, sizes: ModelSizes = ModelSizes(), frame_size: tuple[int, int] = FRAME_SIZE
) -> tuple[DiffusionConfig, DataConfig]:
    """(policy, data) configs; `vision` False is the state-only variant (no camera).

    No augmentation: a random crop or rotation moves the marker in the image, i.e. changes the answer,
    and joint noise would swamp the idle joints (their normalised range is a few ADC counts)."""
    cams = (CAMERA,) if vision else ()
    s = sizes
    policy = DiffusionConfig(
        cameras=cams,
        image_size=frame_size,
        horizon=s.horizon,
        n_obs_steps=s.n_obs_steps,
        n_action_steps=s.n_action_steps,
        encoder_width=s.encoder_width,
        num_keypoints=s.num_keypoints,
        down_dims=s.down_dims,
        step_embed_dim=s.step_embed_dim,
        num_inference_steps=s.num_inference_steps,
        prediction_type=s.prediction_type,
    )
    data = DataConfig(
        path=buffer,
        cameras=cams,
        n_obs_steps=s.n_obs_steps,
        horizon=s.horizon,
        n_action_steps=s.n_action_steps,
        downsample=s.downsample,
        val_fraction=0.0,
        image_size=frame_size,
        random_crop=False,
        rotation_deg=0.0,
        joint_noise_mm=0.0,
    )
    return policy, data


@dataclass(frozen=True)
class Trained:
    policy: LoadedPolicy
    seconds: float
    steps: int
    windows: int
    final_loss: float


def train_policy(
    buffer: Path,
    out_dir: Path,
    *,
    vision: bool,
    steps: int,
    batch_size: int = 32,
    lr: float = 1e-3,
    seed: int = 0,
    sizes: ModelSizes = ModelSizes(),
) -> Trained:
    """Trains the compact DP (or its state-only variant) on `buffer`; returns the EMA policy, ready to run."""
    policy_cfg, data_cfg = configs(buffer, vision, sizes)
    seed_everything(seed)
    train_ds, _, normalizer = make_datasets(data_cfg)
    windows = InMemoryWindows(train_ds, len(train_ds))
    policy = make_policy(policy_cfg)
    cfg = TrainConfig(
        steps=steps,
        batch_size=batch_size,
        lr=lr,
        warmup_steps=min(50, steps // 10),
        seed=seed,
        val_every=steps,
        checkpoint_every=steps,
        out_dir=str(out_dir),
        log_every=max(1, steps // 10),
    )
    t0 = time.perf_counter()
    result = train(policy, windows, cfg, normalizer=normalizer, data_config=data_cfg, policy_type="dp", progress=False)
    seconds = time.perf_counter() - t0
    assert result.last_checkpoint is not None
    loaded = load_policy(result.last_checkpoint)
    return Trained(loaded, seconds, result.step, len(windows), result.train_losses[-1][1])


def _runner_config(seed: int) -> RunnerConfig:
    """50 Hz control; staleness limits above the defaults (0.1 / 0.25 s), since on a loaded 2-core host the
    inference thread can hold the joint-state reader off for more than 0.1 s. A stale stop still fails."""
    return RunnerConfig(control_hz=50.0, max_state_age_s=0.3, max_frame_age_s=0.5, seed=seed)


@dataclass(frozen=True)
class EvalReport:
    outcomes: list[ReachOutcome]
    latency_ms_p50: float
    latency_ms_p95: float
    seconds: float

    @property
    def success_rate(self) -> float:
        return sum(o.success for o in self.outcomes) / max(1, len(self.outcomes))

    @property
    def errors_mm(self) -> npt.NDArray[np.float64]:
        return np.array([o.error_mm for o in self.outcomes])

    def summary(self) -> str:
        e = self.errors_mm
        return (
            f"success {self.success_rate:.0%} ({sum(o.success for o in self.outcomes)}/{len(self.outcomes)}), "
            f"error mean {e.mean():.2f} / median {np.median(e):.2f} / max {e.max():.2f} mm, "
            f"inference p50 {self.latency_ms_p50:.0f} / p95 {self.latency_ms_p95:.0f} ms, {self.seconds:.1f} s"
        )


def evaluate(
    lp: LoadedPolicy,
    hand: DeltaHand,
    cameras: Mapping[str, LatestFrames],
    scene: MarkerScene,
    markers: Sequence[npt.NDArray[np.float64]],
    *,
    duration_s: float = 1.5,
    tol_mm: float = TOLERANCE_MM,
    seed: int = 0,
) -> EvalReport:
    """Per marker: back to rest, show the marker, run the policy closed-loop for `duration_s`, then measure
    finger 0's fingertip (the runner leaves the hand holding its measured pose)."""
    warm_up(lp)
    t0 = time.perf_counter()
    outcomes: list[ReachOutcome] = []
    p50: list[float] = []
    p95: list[float] = []
    for i, marker in enumerate(markers):
        reset_hand(hand)
        scene.set(marker)
        time.sleep(0.1)  # a few camera frames with the new marker
        runner = PolicyRunner(lp, hand, cameras, _runner_config(seed + i))
        res = runner.run(duration_s=duration_s)
        err = fingertip_error(hand, marker)
        x, y, z = (float(v) for v in marker)
        outcomes.append(ReachOutcome((x, y, z), err, err <= tol_mm and res.ok, res.stop_reason))
        p50.append(res.stats.latency_ms_p50)
        p95.append(res.stats.latency_ms_p95)
    return EvalReport(outcomes, float(np.median(p50)), float(np.max(p95)), time.perf_counter() - t0)


@dataclass(frozen=True)
class ExperimentSizes:
    """How much of everything: demos, training steps, evaluated episodes. Defaults: the CI test's."""

    n_demos: int = 32
    dp_steps: int = 600
    state_only_steps: int = 250  # no image to learn: its loss flattens much sooner
    n_eval: int = 10
    n_eval_state_only: int = 6
    eval_duration_s: float = 1.5  # the demos' move takes 0.7 s
    demo_seed: int = 0
    eval_seed: int = 1000  # markers (and the simulator) of the evaluation: unseen in training


@dataclass(frozen=True)
class ExperimentReport:
    sizes: ExperimentSizes
    demo_steps: int
    dp: Trained
    state_only: Trained
    dp_eval: EvalReport
    state_only_eval: EvalReport
    seconds: dict[str, float]  # record, build, train, evaluate, total

    def lines(self) -> list[str]:
        out = [
            f"marker reach, tolerance {TOLERANCE_MM:g} mm (3-D), {self.sizes.n_demos} demos "
            f"({self.demo_steps} steps at 20 Hz)"
        ]
        for name, t, r in (("DP+camera", self.dp, self.dp_eval), ("state-only", self.state_only, self.state_only_eval)):
            out.append(
                f"  {name:<10} train {t.steps} steps ({t.windows} windows) in {t.seconds:.1f} s, "
                f"final loss {t.final_loss:.4f}; closed loop: {r.summary()}"
            )
            out.append("             errors (mm): " + " ".join(f"{o.error_mm:.1f}" for o in r.outcomes))
        out.append("  time: " + ", ".join(f"{k} {v:.1f} s" for k, v in self.seconds.items()))
        return out


def run_experiment(workdir: Path, sizes: ExperimentSizes = ExperimentSizes()) -> ExperimentReport:
    """Record demos on a virtual DeltaHand, build the replay buffer, train the DP with and without the
    camera, and evaluate both closed-loop on a fresh virtual DeltaHand with unseen markers."""
    z = sizes
    t0 = time.perf_counter()
    recordings = workdir / "recordings"
    with VirtualDeltaHand(mode="realtime", seed=z.demo_seed) as sim, DeltaHand(sim.host) as hand:
        hand.sync_clock(8)
        hand.position_mode()
        scene = MarkerScene(hand.kinematics)
        reset_hand(hand)
        with marker_camera(hand, scene) as cam:
            cam.wait_first(5.0)
            session, _ = record_demos(hand, cam, scene, recordings, z.n_demos, np.random.default_rng(z.demo_seed))
    if session.stopped_by != "done" or len(session.saved) != z.n_demos:
        raise RuntimeError(f"recording ended early: {session}")
    t_rec = time.perf_counter()
    built = build_replay_buffer(recordings, workdir / "demos.zarr", BuildConfig(rate_hz=20.0, image_size=FRAME_SIZE))
    if len(built.episodes) != z.n_demos:
        raise RuntimeError(f"episodes skipped by the build: {built.skipped}")
    t_build = time.perf_counter()
    # The simulator is stopped while training: its threads would only take CPU from it.
    dp = train_policy(built.path, workdir / "dp", vision=True, steps=z.dp_steps)
    state_only = train_policy(built.path, workdir / "state_only", vision=False, steps=z.state_only_steps)
    t_train = time.perf_counter()
    with VirtualDeltaHand(mode="realtime", seed=z.eval_seed) as sim, DeltaHand(sim.host) as hand:
        hand.position_mode()
        scene = MarkerScene(hand.kinematics)
        rng = np.random.default_rng(z.eval_seed)
        markers = [scene.sample(rng) for _ in range(z.n_eval)]
        with marker_camera(hand, scene) as cam:
            cam.wait_first(5.0)
            dp_eval = evaluate(dp.policy, hand, {CAMERA: cam}, scene, markers, duration_s=z.eval_duration_s)
            so_eval = evaluate(
                state_only.policy, hand, {}, scene, markers[: z.n_eval_state_only], duration_s=z.eval_duration_s
            )
    t_end = time.perf_counter()
    seconds = {
        "record": t_rec - t0,
        "build": t_build - t_rec,
        "train": t_train - t_build,
        "evaluate": t_end - t_train,
        "total": t_end - t0,
    }
    return ExperimentReport(z, built.steps, dp, state_only, dp_eval, so_eval, seconds)
