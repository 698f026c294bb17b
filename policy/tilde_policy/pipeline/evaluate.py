"""Stage 4, closed-loop evaluation on the hand: K episodes of a trained checkpoint through the policy
runner on the virtual DeltaHand, the world following it; each from the rest pose and a fresh world
reset, until `eval_time_s` or done (the task solved, the hand home), scored by the task's check at
its end (DemoConfig.task: Block Slide by default)."""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import numpy.typing as npt
import torch
from rich.console import Console

from tilde_policy.config.configuration_pipeline import CAMERA, EVAL_SEED, DemoConfig
from tilde_policy.config.configuration_runner import RunnerConfig
from tilde_policy.pipeline.outputs import stage_progress
from tilde_policy.pipeline.results import EvalEpisode
from tilde_policy.pipeline.rig import HeldFor, WorldFollower, at, hand_and_world, move_to_rest
from tilde_policy.runner import LoadedPolicy, PolicyRunner, load_policy, warm_up
from tilde_sdk.camera import Camera
from tilde_sdk.clients.deltahand import DeltaHand
from tilde_sdk.world import World
from tilde_sdk.world.tasks.registry import task_spec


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
    (`done_hold_s` with the task solved and the hand home); success is the task's check at the end
    (first_success_s also notes when it first held)."""
    # One intra-op thread: the tiny model gains nothing from two (27 against 31 ms alone), and beside
    # the world, the camera and the board simulator a second thread mostly waits for a core.
    torch.set_num_threads(1)
    warm_up(lp)
    spec = task_spec(cfg.task)
    rest = spec.rest()
    out: list[EvalEpisode] = []
    with stage_progress(con) as bar:
        task = bar.add_task("evaluation", total=cfg.n_eval, info="")
        for k in range(cfg.n_eval):
            seed = EVAL_SEED + cfg.seed * 1000 + k
            move_to_rest(hand, rest, timeout_s=6.0)
            # Tips placed at rest, not at the measured joints: a hand still on its way back (a slow,
            # loaded machine) must not make the reset put a tip inside the block.
            world.reset(np.random.default_rng(seed), joints_mm=rest)
            first: list[float] = []
            best = [math.inf]
            t0 = world.time
            done = threading.Event()
            settled = HeldFor(cfg.done_hold_s)
            ended: list[float] = []

            def check(
                t0: float = t0, first: list[float] = first, best: list[float] = best,
                settled: HeldFor = settled, done: threading.Event = done, ended: list[float] = ended,
            ) -> None:  # fmt: skip
                if world.task is not None:
                    best[0] = min(best[0], spec.error(world.task.info()))
                ok = world.success()
                if not first and ok:
                    first.append(world.time - t0)
                if not done.is_set() and settled.update(ok and at(hand, rest, 1.0), world.time):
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
                err = spec.error(world.task.info()) if world.task is not None else float("nan")
            if frames:
                video_frames.append(frames)
            out.append(
                EvalEpisode(
                    seed, bool(ok), first[0] if first else None, ended[0] if ended else None, err,
                    res.stop_reason, best[0], realtime, res.stats.latency_ms_p95,
                )
            )  # fmt: skip
            n_ok = sum(e.success for e in out)
            bar.update(task, advance=1, info=f"success {n_ok}/{len(out)}  last error {err:.1f}")
    return out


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
