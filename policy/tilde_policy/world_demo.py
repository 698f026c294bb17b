"""The main job in the simulated world: Block Slide from scripted demonstrations to a closed-loop policy.

1. bring up the virtual rig (the real TeleHand image in simavr, twin UART, virtual DeltaHand) and the
   MuJoCo world, which follows the DeltaHand's measured joints in a background thread (50 Hz);
2. record N demonstrations: a scripted expert (tilde_sdk.world.tasks.block_slide) moves the TeleHand's
   sliders, twin mode carries the motion to the DeltaHand, the recorder takes sliders, targets, joint
   states and the world's in-hand camera; each episode resets the world with its own seed and ends
   once the expert is done and home (`done_hold_s`), as an operator presses "next";
3. build the dataset (zarr replay buffer, 20 Hz, small images) and train a compact diffusion policy;
4. evaluate K closed-loop episodes through the policy runner (the virtual DeltaHand alone, POSITION
   mode), each until `eval_time_s` or done (the block in the goal, the hand home), success by the
   task's check at the end of each episode (`world.task.success()`);
5. print the success rate; write plots and an mp4 of a few evaluation episodes to the output folder.

    python -m tilde_policy.world_demo [--demos 50] [--train-steps 3000] [--eval 30] [--out build/world_demo]
    python -m tilde_policy.world_demo --checkpoint CKPT --out build/world_eval   # stage 4 alone
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from tilde_policy.config.configuration_data import DataConfig
from tilde_policy.config.configuration_models import BCConfig, DiffusionConfig, IBCConfig, ModelConfig
from tilde_policy.config.configuration_runner import RunnerConfig
from tilde_policy.config.configuration_train import TrainConfig
from tilde_policy.data import make_datasets
from tilde_policy.data.in_memory import InMemoryWindows
from tilde_policy.models import make_policy
from tilde_policy.runner import LoadedPolicy, PolicyRunner, load_policy
from tilde_policy.train import seed_everything, train
from tilde_sdk.camera import Camera
from tilde_sdk.clients.deltahand import DeltaHand
from tilde_sdk.clients.telehand import TeleHand
from tilde_sdk.dataset import BuildConfig, ReplayBuffer, build_replay_buffer
from tilde_sdk.paths import REPO_ROOT
from tilde_sdk.protocol import messages as m
from tilde_sdk.recorder import RecordingSession, SessionConfig, SessionResult, SessionStatus, load_episode
from tilde_sdk.recorder.keys import EpisodeKey, QueueKeys
from tilde_sdk.sim import VirtualDeltaHand
from tilde_sdk.sim.rig import VirtualRig
from tilde_sdk.tools.plot import from_recording, make_episode_plots
from tilde_sdk.twin import engage
from tilde_sdk.world import BlockSlide, World, hand_camera
from tilde_sdk.world.tasks.block_slide import DEMO_NEAR_START_P, BlockSlideExpert, BlockSlideExpertConfig

F64 = npt.NDArray[np.float64]
CAMERA = "in_hand"
DEMO_SEED, EVAL_SEED = 0, 100_000  # evaluation resets never seen in the demonstrations


@dataclass(frozen=True)
class DemoConfig:
    """The pipeline's sizes. The defaults are the full run; the CI smoke test shrinks them."""

    n_demos: int = 50  # the issue allows <= 50
    train_steps: int = 3000
    n_eval: int = 30  # the issue asks >= 20; one checkpoint's 20-episode scores moved +-10 points; ~65 s more
    episode_time_s: float = 6.0  # the expert is done in 2-4 s (6 s at worst, world only)
    reset_time_s: float = 0.5  # the hand is home by then (the expert ends there); the next scene is set up in it
    # 10 s, not 7: the episodes that failed at 7 s were mostly still pushing, 4-6 mm out (three
    # checkpoints, 40 unseen resets without boards: 31->36, 36->38, 30->31/40 at 7->10 s; 14 s adds
    # one more). The paper's Block Slide demonstrations took ~17 s (docs/world.md).
    eval_time_s: float = 10.0
    # An episode ends once it is done, held this long, as an operator presses "next" (LeRobot's right
    # arrow): a demonstration once the expert is home, an evaluation once the block is in the goal
    # with the hand home. None runs every episode to its time limit. The recorded tail still gives
    # "done, stay" windows (1 s: 10 steps at 10 Hz); the job records in ~280 s instead of ~327 and
    # evaluates in 137-160 s instead of ~160 (docs/world.md).
    done_hold_s: float | None = 1.0
    image_size: tuple[int, int] = (48, 64)  # (h, w) in the replay buffer: ~1 mm per px at the block top
    batch_size: int = 64
    lr: float = 1e-3
    n_videos: int = 3  # evaluation episodes written to the mp4
    n_episode_plots: int = 2  # demonstrations plotted (desired against actual, rates, mapping error)
    expert_modes: str = "any"  # BlockSlideExpertConfig.modes: "any" is the multimodal expert (docs/world.md)
    # The share of demonstrations that start with the block 4.5-8 mm short of the goal, the hand at
    # rest (BlockSlide.near_start_p): where a policy that stopped short ends up (docs/world.md).
    near_start_p: float = DEMO_NEAR_START_P
    keep_failed: bool = False  # train on the expert's failed demonstrations too (else set aside)
    seed: int = 0
    # The compact DP: "sample" prediction learns in hundreds of steps; downsample 2 = 0.1 s steps.
    horizon: int = 16
    # One observation step, not DP's two: as good within the spread (two rig datasets trained both
    # ways, 40 unseen resets without boards: 33 and 37/40 with two, 37 and 30/40 with one) and half
    # the encoder and loader work, so training takes ~407 s instead of 519-638 s in the job; that
    # pays for the 30 evaluation episodes (docs/world.md).
    n_obs_steps: int = 1
    # 1.2 s executed per chunk: every new chunk is a fresh draw between pushing on and going home, and
    # fewer draws stop short less often (one checkpoint, 40 board-less resets: 4 steps 18/40, 8 steps
    # 27/40, 12 steps 34/40, 15 steps 34/40; through the rig 8 steps 70 %, 12 steps 90 %; docs/world.md).
    n_action_steps: int = 12
    # Training windows hold at least this many real actions after the observations (DataConfig's
    # n_action_steps): 12 adds windows padded with the hand at rest, which taught stopping (the same
    # dataset: 25/40 board-less, 70 % on the rig, against 33/40 and 90 % with 8).
    window_action_steps: int = 8
    downsample: int = 2
    encoder_width: int = 8
    num_keypoints: int = 16
    encoder_stem: str = "small"  # /8: the 48x64 image keeps a 6x8 map to localise the block on
    down_dims: tuple[int, ...] = (32, 64, 128)  # ~8 steps/s at batch 64 on the 2 idle cores
    num_inference_steps: int = 10
    mlp_dims: tuple[int, ...] = (512, 512, 256)  # BC and IBC (ablation only)

    def __post_init__(self) -> None:
        if not 0.0 <= self.near_start_p <= 1.0:
            raise ValueError(f"DemoConfig.near_start_p must be in [0, 1], got {self.near_start_p}")
        if self.done_hold_s is not None and not 0.0 <= self.done_hold_s < self.episode_time_s:
            raise ValueError(
                f"DemoConfig.done_hold_s must be None or in [0, episode_time_s={self.episode_time_s}), "
                f"got {self.done_hold_s}"
            )


@dataclass
class EvalEpisode:
    seed: int
    success: bool
    first_success_s: float | None  # first time the task's check passed within the episode
    done_s: float | None  # when the episode ended done (block in the goal, hand home, held), or None
    distance_mm: float  # block centre to goal at the end
    stop_reason: str
    closest_mm: float = float("nan")  # the nearest the block came to the goal within the episode
    world_realtime: float = float("nan")  # simulated s per wall s (below 1: the world fell behind)
    latency_ms_p95: float = float("nan")  # the runner's observation-to-chunk latency


@dataclass
class DemoResult:
    out: Path
    recorded: list[Path] = field(default_factory=list)
    dataset: Path | None = None
    dataset_steps: int = 0
    checkpoint: Path | None = None
    final_loss: float = float("nan")
    evaluation: list[EvalEpisode] = field(default_factory=list)
    expert_success: list[bool] = field(default_factory=list)
    video: Path | None = None
    plot: Path | None = None
    mapping_error_mm: list[float] = field(default_factory=list)  # per plotted demonstration
    times_s: dict[str, float] = field(default_factory=dict)

    @property
    def success_rate(self) -> float:
        return sum(e.success for e in self.evaluation) / max(1, len(self.evaluation))


class HeldFor:
    """Whether a condition has held without a break for `hold_s` on the caller's clock: when an
    episode is done (a demonstration's expert home, an evaluation's block in the goal with the hand
    home), not a moment's pass of the check on the way through. `hold_s` None: it never holds."""

    def __init__(self, hold_s: float | None) -> None:
        self.hold_s = hold_s if hold_s is not None else math.inf
        self._since: float | None = None

    def reset(self) -> None:
        self._since = None

    def update(self, ok: bool, now: float) -> bool:
        if not ok:
            self._since = None
            return False
        if self._since is None:
            self._since = now
        return now - self._since >= self.hold_s


class WorldFollower:
    """The world following the hand's measured joints in its own thread, paced to the wall clock.
    `on_step` (optional) runs after every step, under the world's lock (success checks)."""

    def __init__(self, world: World, hand: DeltaHand, rate_hz: float = 50.0) -> None:
        self.world, self.hand, self.dt = world, hand, 1.0 / rate_hz
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="world-follow", daemon=True)
        self.on_step: Callable[[], None] | None = None
        self.error: BaseException | None = None

    def __enter__(self) -> WorldFollower:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(2.0)

    def _run(self) -> None:
        next_t = time.monotonic()
        try:
            while not self._stop.is_set():
                with self.world.lock:
                    self.world.follow(self.hand, self.dt)
                    if self.on_step is not None:
                        self.on_step()
                next_t += self.dt
                lag = next_t - time.monotonic()
                if lag > 0:
                    time.sleep(lag)
                else:  # behind (a loaded machine): do not try to catch up in a burst
                    next_t = time.monotonic()
        except BaseException as exc:  # surface to the main thread rather than die silently
            self.error = exc


# ---- stage 2: demonstrations ------------------------------------------------------------------------
def _progress(con: Console) -> Progress:
    """The stage bar: what, progress, count, detail, time so far."""
    return Progress(
        TextColumn("      {task.description:<24}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[info]}"),
        TimeElapsedColumn(),
        console=con,
    )


def record_demos(
    rig: VirtualRig,
    tele: TeleHand,
    hand: DeltaHand,
    world: World,
    cam: Camera,
    root: Path,
    cfg: DemoConfig,
    con: Console,
) -> tuple[SessionResult, list[bool]]:
    """N episodes through the real pipeline; returns the session's result and the expert's success per
    episode (the task's check when each episode ends)."""
    rest = BlockSlideExpertConfig().rest_joints()
    expert_ok: list[bool] = []
    state: dict[str, Any] = {"near": 0}
    keys = QueueKeys()  # "next" once the expert is done and home: the operator ends the episode
    home = HeldFor(cfg.done_hold_s)
    task = world.task
    if not isinstance(task, BlockSlide):
        raise TypeError(f"record_demos needs a BlockSlide world, got {type(task).__name__}")
    session_cfg = SessionConfig(
        root=root,
        task="block_slide: push the block into the green disc",
        num_episodes=cfg.n_demos,
        episode_time_s=cfg.episode_time_s,
        reset_time_s=cfg.reset_time_s,
        rig={"rig": "virtual", "teleop": "direct twin", "world": "mujoco block_slide", "expert": "BlockSlideExpert"},
        calibration=tele.calibration().to_dict(),
        status_interval_s=0.05,  # the done check below runs on the ticks
    )

    def prepare(index: int) -> None:
        """Episode `index`'s scene and expert, set up before its recording starts, with the hand back
        at rest: the expert's plan takes 0.2-0.4 s, which, recorded, would begin the demonstration
        with that much more idle hand than the board-less ones have."""
        _wait_until(lambda: _at(hand, rest, 0.3), 2.0)
        rng = np.random.default_rng(DEMO_SEED + cfg.seed * 1000 + index)
        world.reset(rng, joints_mm=rest)
        expert = BlockSlideExpert(world, rng, BlockSlideExpertConfig(modes=cfg.expert_modes), rest)
        state["next"] = (index, expert, task.near_start)

    with _progress(con) as bar:
        bar_task = bar.add_task("demonstrations", total=cfg.n_demos, info="")

        def show(s: SessionStatus) -> None:
            if s.event == "started":
                if "preparing" in state:
                    state.pop("preparing").join()
                if state.get("next", (None,))[0] != s.episode_index:  # a discarded episode's redo
                    prepare(s.episode_index)
                _, expert, near = state.pop("next")
                state["near"] += near
                state["expert"] = expert
                home.reset()
                rig.operator.play(expert.pose)
            elif s.event == "tick" and s.phase == "recording" and "expert" in state and "ended" not in state:
                if home.update(state["expert"].done and _at(hand, rest, 0.3), time.monotonic()):
                    state["ended"] = True
                    keys.press(EpisodeKey.NEXT)
            elif s.event == "saved" or (s.event == "reset" and "expert" in state):
                if "expert" in state:
                    expert_ok.append(world.success())
                    del state["expert"]
                state.pop("ended", None)
                rig.operator.play(lambda _t: [float(v) for v in rest])
                if s.event == "saved" and s.saved < cfg.n_demos:  # in the reset phase, off the session's thread
                    th = state["preparing"] = threading.Thread(target=prepare, args=(s.episode_index + 1,), daemon=True)
                    th.start()
            ok = sum(expert_ok)
            info = f"expert ok {ok}/{len(expert_ok)}, near starts {state['near']}  {s.phase}"
            bar.update(bar_task, completed=s.saved, info=info, description=f"episode {s.episode_index}")
            if s.event == "warning":
                bar.console.print(f"      [yellow]{s.message}")

        task.near_start_p = cfg.near_start_p
        try:
            prepare(0)
            result = RecordingSession(
                session_cfg, deltahand=hand, telehand=tele, cameras=[cam], keys=keys, on_status=show
            ).run()
        finally:
            task.near_start_p = 0.0  # evaluation resets are the task's own
        bar.update(bar_task, completed=len(result.saved))
    return result, expert_ok


def _successful(recorded: list[Path], ok: list[bool], out: Path, keep_failed: bool) -> Path:
    """The folder to build the dataset from: every recording, or (filtered behaviour cloning) only those
    whose episode ended in success, linked into out/train_recordings (the recordings stay as they are)."""
    if keep_failed or len(ok) != len(recorded) or all(ok) or not any(ok):
        return recorded[0].parent
    root = out / "train_recordings"
    root.mkdir()
    for path, good in zip(recorded, ok, strict=True):
        if good:
            (root / path.name).symlink_to(path.resolve(), target_is_directory=True)
    return root


def _wait_until(ok: Callable[[], bool], timeout_s: float) -> bool:
    t_end = time.monotonic() + timeout_s
    while not ok():
        if time.monotonic() >= t_end:
            return False
        time.sleep(0.02)
    return True


def _measured(hand: DeltaHand, default: F64) -> F64:
    st = hand.latest(m.JointState)
    return default if st is None else np.asarray(st.position_um, dtype=np.float64) / 1000.0


# ---- stage 3: training --------------------------------------------------------------------------------
def policy_configs(
    buffer: Path, cfg: DemoConfig, policy_type: str = "dp", cameras: tuple[str, ...] = (CAMERA,)
) -> tuple[ModelConfig, DataConfig]:
    """The compact policy: DP (the main job), or the BC and IBC baselines for the ablation, with the
    in-hand camera or (cameras=()) state only. The same encoder, horizons and data for all three. No
    crop or rotation augmentation: they move the block in the image, i.e. change the answer."""
    common: dict[str, Any] = {
        "cameras": cameras,
        "image_size": cfg.image_size,
        "horizon": cfg.horizon,
        "n_obs_steps": cfg.n_obs_steps,
        "n_action_steps": cfg.n_action_steps,
        "encoder_width": cfg.encoder_width,
        "num_keypoints": cfg.num_keypoints,
        "encoder_stem": cfg.encoder_stem,
    }
    policy: ModelConfig
    if policy_type == "dp":
        policy = DiffusionConfig(
            **common,
            down_dims=cfg.down_dims,
            num_inference_steps=cfg.num_inference_steps,
            prediction_type="sample",
        )
    elif policy_type == "bc":
        policy = BCConfig(**common, hidden_dims=cfg.mlp_dims)
    elif policy_type == "ibc":
        policy = IBCConfig(**common, hidden_dims=cfg.mlp_dims)
    else:
        raise ValueError(f"policy_type must be dp, bc or ibc, got {policy_type!r}")
    data = DataConfig(
        path=buffer,
        cameras=cameras,
        n_obs_steps=cfg.n_obs_steps,
        horizon=cfg.horizon,
        n_action_steps=cfg.window_action_steps,
        downsample=cfg.downsample,
        val_fraction=0.0,
        image_size=cfg.image_size,
        random_crop=False,
        rotation_deg=0.0,
        joint_noise_mm=0.0,
    )
    return policy, data


def train_policy(
    buffer: Path,
    out_dir: Path,
    cfg: DemoConfig,
    progress: bool = True,
    policy_type: str = "dp",
    cameras: tuple[str, ...] = (CAMERA,),
) -> tuple[Path, list[tuple[int, float]]]:
    """Train the compact policy on `buffer`; returns (last checkpoint, the (step, loss) log)."""
    policy_cfg, data_cfg = policy_configs(buffer, cfg, policy_type, cameras)
    seed_everything(cfg.seed)
    train_ds, _, normalizer = make_datasets(data_cfg)
    windows = InMemoryWindows(train_ds, len(train_ds))
    policy = make_policy(policy_cfg)
    tcfg = TrainConfig(
        steps=cfg.train_steps,
        batch_size=min(cfg.batch_size, len(windows)),
        lr=cfg.lr,
        warmup_steps=min(50, cfg.train_steps // 10),
        seed=cfg.seed,
        val_every=cfg.train_steps,
        checkpoint_every=cfg.train_steps,
        out_dir=str(out_dir),
        log_every=max(1, cfg.train_steps // 20),
    )
    result = train(
        policy, windows, tcfg, normalizer=normalizer, data_config=data_cfg, policy_type=policy_type, progress=progress
    )
    if result.last_checkpoint is None:
        raise RuntimeError("training wrote no checkpoint")
    return Path(result.last_checkpoint), [(int(a), float(b)) for a, b in result.train_losses]


# ---- stage 4: closed-loop evaluation ----------------------------------------------------------------
def _warm_up(lp: LoadedPolicy) -> None:
    """One inference on dummy input: the first episode should not pay torch's start-up."""
    c = lp.policy.config
    obs: dict[str, torch.Tensor] = {"state": torch.zeros(1, c.n_obs_steps, c.state_dim)}
    for cam in c.cameras:
        obs["img_" + cam] = torch.zeros(1, c.n_obs_steps, 3, *c.image_size)
    with torch.no_grad():
        lp.policy.predict_action(obs)


def _at(hand: DeltaHand, joints: F64, tol_mm: float) -> bool:
    return float(np.max(np.abs(_measured(hand, joints + 100.0) - joints))) <= tol_mm


def move_to_rest(hand: DeltaHand, rest: F64, timeout_s: float = 3.0, tol_mm: float = 0.3) -> None:
    """POSITION-mode targets to the rest pose; returns once the measured joints are there."""
    hand.set_targets(rest)
    _wait_until(lambda: _at(hand, rest, tol_mm), timeout_s)


@contextmanager
def _frames_grabbed(cam: Camera, frames: list[npt.NDArray[np.uint8]], fps: float, on: bool) -> Iterator[None]:
    """Collect the camera's newest frame at `fps` in a thread while the block runs (when `on`)."""
    stop = threading.Event()

    def grab() -> None:
        while not stop.wait(1.0 / fps):
            f = cam.latest()
            if f is not None:
                frames.append(np.asarray(f.image).copy())

    th = threading.Thread(target=grab, daemon=True)
    if on:
        th.start()
    try:
        yield
    finally:
        stop.set()
        if on:
            th.join(1.0)


def evaluate(
    lp: LoadedPolicy,
    hand: DeltaHand,
    world: World,
    follower: WorldFollower,
    cam: Camera,
    cfg: DemoConfig,
    con: Console,
    video_frames: list[list[npt.NDArray[np.uint8]]],
) -> list[EvalEpisode]:
    """K episodes: rest pose, a new world reset, the policy closed-loop for eval_time_s or until done
    (`done_hold_s` with the block in the goal and the hand home); success is the task's check at the
    end (first_success_s also notes when it first held)."""
    # One intra-op thread: the tiny model gains nothing from two (27 against 31 ms alone), and beside
    # the world, the camera and the board simulator a second thread mostly waits for a core.
    torch.set_num_threads(1)
    _warm_up(lp)
    rest = BlockSlideExpertConfig().rest_joints()
    out: list[EvalEpisode] = []
    with _progress(con) as bar:
        task = bar.add_task("evaluation", total=cfg.n_eval, info="")
        for k in range(cfg.n_eval):
            seed = EVAL_SEED + cfg.seed * 1000 + k
            move_to_rest(hand, rest, timeout_s=6.0)
            # Tips placed at rest, not at the measured joints: a hand still on its way back (a slow,
            # loaded machine) must not make the reset put a tip inside the block.
            world.reset(np.random.default_rng(seed), joints_mm=rest)
            first: list[float] = []
            closest = [math.inf]
            t0 = world.time
            done = threading.Event()
            settled = HeldFor(cfg.done_hold_s)
            ended: list[float] = []

            def check(
                t0: float = t0, first: list[float] = first, closest: list[float] = closest,
                settled: HeldFor = settled, done: threading.Event = done, ended: list[float] = ended,
            ) -> None:  # fmt: skip
                if world.task is not None:
                    closest[0] = min(closest[0], world.task.info()["distance_mm"])
                ok = world.success()
                if not first and ok:
                    first.append(world.time - t0)
                if not done.is_set() and settled.update(ok and _at(hand, rest, 1.0), world.time):
                    ended.append(world.time - t0)
                    done.set()

            follower.on_step = check
            time.sleep(0.15)  # a few camera frames of the new scene before the first observation
            frames: list[npt.NDArray[np.uint8]] = []
            with _frames_grabbed(cam, frames, 15.0, k < cfg.n_videos):
                runner = PolicyRunner(lp, hand, {CAMERA: cam}, RunnerConfig(control_hz=50.0, seed=cfg.seed + k))
                wall0, sim0 = time.monotonic(), world.time
                runner.start(duration_s=cfg.eval_time_s)
                res = None
                while res is None:
                    res = runner.stop() if done.is_set() else runner.wait(0.02)
                realtime = (world.time - sim0) / max(1e-9, time.monotonic() - wall0)
            follower.on_step = None
            with world.lock:
                ok = world.success()
                dist = world.task.info()["distance_mm"] if world.task is not None else float("nan")
            if frames:
                video_frames.append(frames)
            out.append(
                EvalEpisode(
                    seed, bool(ok), first[0] if first else None, ended[0] if ended else None, dist,
                    res.stop_reason, closest[0], realtime, res.stats.latency_ms_p95,
                )
            )  # fmt: skip
            n_ok = sum(e.success for e in out)
            bar.update(task, advance=1, info=f"success {n_ok}/{len(out)}  last {dist:.1f} mm")
    return out


# ---- stage 5: figures ----------------------------------------------------------------------------------
def write_video(episodes: list[list[npt.NDArray[np.uint8]]], path: Path, fps: float = 15.0) -> Path:
    """The evaluation episodes' in-hand frames, one after another, as an H.264 mp4 (PyAV)."""
    import av

    frames = [f for ep in episodes for f in ep]
    if not frames:
        raise ValueError("no frames to write")
    h, w = frames[0].shape[:2]
    with av.open(str(path), "w") as container:
        stream = container.add_stream("libx264", rate=int(fps))
        stream.width, stream.height = w - w % 2, h - h % 2
        stream.pix_fmt = "yuv420p"
        for f in frames:
            frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(f[: stream.height, : stream.width]), format="rgb24")
            for packet in stream.encode(frame):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return path


def write_plot(result: DemoResult, losses: list[tuple[int, float]], path: Path) -> Path:
    """Training loss, final distance per evaluation episode (tolerance line), time to first success."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(14, 4))
    if losses:
        s, v = zip(*losses, strict=True)
        ax[0].plot(s, v)
        ax[0].set_yscale("log")
    ax[0].set(title="training loss", xlabel="step")
    ev = result.evaluation
    colors = ["tab:green" if e.success else "tab:red" for e in ev]
    ax[1].bar(range(len(ev)), [e.distance_mm for e in ev], color=colors)
    ax[1].axhline(4.0, color="k", ls="--", lw=1, label="tolerance 4 mm")
    ax[1].set(title=f"evaluation: success {result.success_rate:.0%} ({len(ev)} episodes)", xlabel="episode",
              ylabel="block to goal at the end (mm)")  # fmt: skip
    ax[1].legend()
    firsts = [e.first_success_s for e in ev if e.first_success_s is not None]
    ax[2].hist(firsts, bins=10)
    ax[2].set(title="time to first success", xlabel="s")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def write_episode_plots(recorded: list[Path], out: Path, con: Console) -> list[float]:
    """`tilde plot` figures of a few demonstrations; returns their mapping errors (the paper's figure:
    mean |desired - actual| per joint, mm)."""
    errors = []
    for path in recorded:
        with load_episode(path) as ep:
            report = make_episode_plots(from_recording(ep), out / path.name)
        errors.append(report.mapping_error.mean_mm)
        con.print(f"      {out / path.name}: mapping error {report.mapping_error.mean_mm:.3f} mm (paper: 0.20-0.23)")
    return errors


# ---- the pipeline ----------------------------------------------------------------------------------------
@contextmanager
def rig_and_world(
    workdir: Path, world: World
) -> Iterator[tuple[VirtualRig, TeleHand, DeltaHand, WorldFollower, Camera]]:
    """The virtual rig with the world following its DeltaHand and the world's in-hand camera."""
    with (
        VirtualRig(workdir=workdir) as rig,
        TeleHand(rig.telehand_port) as tele,
        DeltaHand(rig.deltahand_port) as hand,
        WorldFollower(world, hand) as follower,
        hand_camera(world, name=CAMERA) as cam,
    ):
        cam.wait_first(10.0)
        yield rig, tele, hand, follower, cam


@contextmanager
def hand_and_world(workdir: Path, world: World) -> Iterator[tuple[DeltaHand, WorldFollower, Camera]]:
    """The virtual DeltaHand alone with the world following it and the world's in-hand camera: the
    policy drives the hand, so no TeleHand runs (its simulator would take most of a core from the
    policy's inference)."""
    workdir.mkdir(parents=True, exist_ok=True)
    with (
        VirtualDeltaHand(
            mode="realtime", storage=workdir / "deltahand.flash", log=workdir / "deltahand_sim.log"
        ) as sim,
        DeltaHand(sim.host) as hand,
        WorldFollower(world, hand) as follower,
        hand_camera(world, name=CAMERA) as cam,
    ):
        cam.wait_first(10.0)
        yield hand, follower, cam


def evaluate_on_hand(
    ckpt: Path, out: Path, world: World, cfg: DemoConfig, con: Console
) -> tuple[list[EvalEpisode], list[list[npt.NDArray[np.uint8]]]]:
    """Stage 4: the checkpoint closed loop on a fresh virtual DeltaHand with `world` following it;
    returns the episodes and the frames of the first few (for the mp4)."""
    lp = load_policy(ckpt)
    videos: list[list[npt.NDArray[np.uint8]]] = []
    with hand_and_world(out / "hand_eval", world) as (hand, follower, cam):
        hand.position_mode()
        episodes = evaluate(lp, hand, world, follower, cam, cfg, con, videos)
    return episodes, videos


def run_demo(out: Path, cfg: DemoConfig | None = None, con: Console | None = None) -> DemoResult:
    """The whole main job; every stage's artefact lands under `out` (removed first). The rig is shut
    down while the policy trains: its two simulators, the world and the camera would take half the
    two cores from training."""
    cfg = cfg if cfg is not None else DemoConfig()
    con = con if con is not None else Console(highlight=False)
    torch.set_num_threads(max(1, min(2, torch.get_num_threads())))
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    res = DemoResult(out)
    losses: list[tuple[int, float]] = []
    t_all = time.perf_counter()
    rest = BlockSlideExpertConfig().rest_joints()

    con.print("[bold][1/5][/] virtual rig (simavr TeleHand ⇄ twin UART ⇄ virtual DeltaHand) and the MuJoCo world")
    t = time.perf_counter()
    world = World(BlockSlide())
    with rig_and_world(out / "rig", world) as (rig, tele, hand, follower, cam):
        # Engage needs the sliders near the DeltaHand's pose; then the sliders glide to the rest pose.
        start = _measured(hand, rest)
        rig.operator.play(lambda _t: [float(v) for v in start])
        time.sleep(0.2)
        engaged = engage(tele, hand, "direct")
        rig.operator.play(lambda t: [float(v) for v in start + min(1.0, t / 1.0) * (rest - start)])
        time.sleep(1.6)
        res.times_s["bring_up"] = time.perf_counter() - t
        con.print(f"      engaged in {engaged.report.ramp_s:.2f} s; world follows at 50 Hz, camera 30 fps")

        until = "" if cfg.done_hold_s is None else f", ended {cfg.done_hold_s:g} s after the expert is home"
        con.print(
            f"[bold][2/5][/] recording {cfg.n_demos} demonstrations (up to {cfg.episode_time_s:g} s each{until}) "
            "via twin mode"
        )
        t = time.perf_counter()
        session, res.expert_success = record_demos(rig, tele, hand, world, cam, out / "recordings", cfg, con)
        res.recorded = list(session.saved)
        res.times_s["record"] = time.perf_counter() - t
        if follower.error is not None:
            raise RuntimeError(f"the world thread died: {follower.error!r}")
        engaged.stop()
    con.print(
        f"      {len(res.recorded)} saved ({session.stopped_by}); expert success "
        f"{sum(res.expert_success)}/{len(res.expert_success)}"
    )
    if not res.recorded:
        raise RuntimeError(f"no demonstration saved ({session.stopped_by}: {session.error})")

    con.print(f"[bold][3/5][/] dataset at 20 Hz ({cfg.image_size[0]}x{cfg.image_size[1]} images), compact DP training")
    t = time.perf_counter()
    train_root = _successful(res.recorded, res.expert_success, out, cfg.keep_failed)
    built = build_replay_buffer(train_root, out / "dataset.zarr", BuildConfig(rate_hz=20.0, image_size=cfg.image_size))
    res.dataset, res.dataset_steps = built.path, built.steps
    rb = ReplayBuffer(built.path)
    con.print(
        f"      {rb.n_episodes} episodes ({'all' if train_root == out / 'recordings' else 'the successful'} "
        f"demonstrations), {built.steps} steps; keys {', '.join(sorted(rb.keys()))}"
    )
    res.times_s["dataset"] = time.perf_counter() - t
    t = time.perf_counter()
    ckpt, losses = train_policy(built.path, out / "train", cfg)
    res.checkpoint = ckpt
    res.final_loss = losses[-1][1] if losses else float("nan")
    res.times_s["train"] = time.perf_counter() - t
    con.print(f"      {cfg.train_steps} steps in {res.times_s['train']:.0f} s, final loss {res.final_loss:.4f}; {ckpt}")

    until = "" if cfg.done_hold_s is None else " or until done (block in the goal, hand home)"
    con.print(
        f"[bold][4/5][/] closed-loop evaluation: {cfg.n_eval} episodes of up to {cfg.eval_time_s:g} s{until} "
        "through the runner"
    )
    t = time.perf_counter()
    res.evaluation, videos = evaluate_on_hand(ckpt, out, world, cfg, con)
    res.times_s["evaluate"] = time.perf_counter() - t

    con.print("[bold][5/5][/] results")
    t = time.perf_counter()
    if videos:
        res.video = write_video(videos, out / "evaluation.mp4")
    res.plot = write_plot(res, losses, out / "evaluation.png")
    res.mapping_error_mm = write_episode_plots(res.recorded[: cfg.n_episode_plots], out / "plots", con)
    res.times_s["figures"] = time.perf_counter() - t
    res.times_s["total"] = time.perf_counter() - t_all
    summary = {
        "config": asdict(cfg),
        "success_rate": res.success_rate,
        "evaluation": [asdict(e) for e in res.evaluation],
        "expert_success": res.expert_success,
        "dataset_steps": res.dataset_steps,
        "final_loss": res.final_loss,
        "mapping_error_mm": res.mapping_error_mm,
        "times_s": res.times_s,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=str))
    n_ok = sum(e.success for e in res.evaluation)
    con.print(
        f"      [bold]Block Slide success {res.success_rate:.0%} ({n_ok}/{len(res.evaluation)})[/] with "
        f"{len(res.recorded)} demonstrations; stage times "
        + ", ".join(f"{k} {v:.0f} s" for k, v in res.times_s.items())
    )
    con.print(f"      {out / 'evaluation.png'}, {res.video or '(no video)'}, {out / 'summary.json'}")
    return res


def evaluate_checkpoint(ckpt: Path, out: Path, cfg: DemoConfig | None = None, con: Console | None = None) -> DemoResult:
    """Stage 4 and the figures alone: a trained checkpoint, K closed-loop episodes on a fresh virtual
    DeltaHand and world, results under `out` (removed first)."""
    cfg = cfg if cfg is not None else DemoConfig()
    con = con if con is not None else Console(highlight=False)
    torch.set_num_threads(max(1, min(2, torch.get_num_threads())))
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    res = DemoResult(out, checkpoint=ckpt)
    t = time.perf_counter()
    con.print(f"[bold]evaluation[/] of {ckpt}: {cfg.n_eval} episodes of {cfg.eval_time_s:g} s through the runner")
    res.evaluation, videos = evaluate_on_hand(ckpt, out, World(BlockSlide()), cfg, con)
    res.times_s["evaluate"] = time.perf_counter() - t
    if videos:
        res.video = write_video(videos, out / "evaluation.mp4")
    res.plot = write_plot(res, [], out / "evaluation.png")
    summary = {"checkpoint": str(ckpt), "config": asdict(cfg), "success_rate": res.success_rate,
               "evaluation": [asdict(e) for e in res.evaluation], "times_s": res.times_s}  # fmt: skip
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=str))
    n_ok = sum(e.success for e in res.evaluation)
    con.print(f"      [bold]Block Slide success {res.success_rate:.0%} ({n_ok}/{len(res.evaluation)})[/]; {out}")
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    d = DemoConfig()
    ap.add_argument("--demos", type=int, default=d.n_demos)
    ap.add_argument("--train-steps", type=int, default=d.train_steps)
    ap.add_argument("--eval", type=int, default=d.n_eval)
    ap.add_argument("--episode-time", type=float, default=d.episode_time_s)
    ap.add_argument("--eval-time", type=float, default=d.eval_time_s)
    ap.add_argument("--near-start-p", type=float, default=d.near_start_p, help="share of demos begun near the goal")
    ap.add_argument("--seed", type=int, default=d.seed)
    ap.add_argument("--out", type=Path, default=REPO_ROOT / "build" / "world_demo")
    ap.add_argument("--checkpoint", type=Path, help="only evaluate this trained checkpoint (stage 4 and figures)")
    a = ap.parse_args(argv)
    cfg = DemoConfig(
        n_demos=a.demos,
        train_steps=a.train_steps,
        n_eval=a.eval,
        episode_time_s=a.episode_time,
        eval_time_s=a.eval_time,
        near_start_p=a.near_start_p,
        seed=a.seed,
    )
    con = Console(highlight=False, width=None if sys.stdout.isatty() else 120)
    res = evaluate_checkpoint(a.checkpoint, a.out, cfg, con) if a.checkpoint else run_demo(a.out, cfg, con)
    return 0 if res.evaluation else 1


if __name__ == "__main__":
    sys.exit(main())
