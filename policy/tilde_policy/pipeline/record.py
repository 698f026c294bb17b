"""Stage 2, demonstrations through the virtual rig: the task's scripted expert (DemoConfig.task, the
world's registry) moves the TeleHand's sliders, twin mode carries the motion to the DeltaHand, and the
SDK's RecordingSession records sliders, targets, joint states and the world's in-hand camera; each
episode resets the world with its own seed and ends once the expert is done and home, as an operator
presses "next"."""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console

from tilde_policy.config.configuration_pipeline import DEMO_SEED, DemoConfig
from tilde_policy.pipeline.outputs import stage_progress
from tilde_policy.pipeline.rig import HeldFor, at, wait_until
from tilde_sdk.camera import Camera
from tilde_sdk.clients.deltahand import DeltaHand
from tilde_sdk.clients.telehand import TeleHand
from tilde_sdk.recorder import RecordingSession, SessionConfig, SessionResult, SessionStatus
from tilde_sdk.recorder.keys import EpisodeKey, QueueKeys
from tilde_sdk.sim.rig import VirtualRig
from tilde_sdk.world import BlockSlide, World
from tilde_sdk.world.tasks.block_slide import BlockSlideExpertConfig
from tilde_sdk.world.tasks.registry import task_spec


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
    spec = task_spec(cfg.task)
    rest = spec.rest()
    expert_ok: list[bool] = []
    state: dict[str, Any] = {"near": 0}
    keys = QueueKeys()  # "next" once the expert is done and home: the operator ends the episode
    home = HeldFor(cfg.done_hold_s)
    task = world.task
    if task is None or type(task) is not type(spec.task(None)):
        raise TypeError(f"record_demos: {cfg.task} needs a {type(spec.task(None)).__name__} world, got {task!r}")
    # Block Slide's expert takes the main job's modes (DemoConfig.expert_modes); the others their spec's.
    expert_cfg = BlockSlideExpertConfig(modes=cfg.expert_modes) if isinstance(task, BlockSlide) else spec.expert_config
    session_cfg = SessionConfig(
        root=root,
        task=f"{cfg.task}: {(type(task).__doc__ or '').strip().splitlines()[0]}",
        num_episodes=cfg.n_demos,
        episode_time_s=cfg.episode_time_s,
        reset_time_s=cfg.reset_time_s,
        rig={
            "rig": "virtual",
            "teleop": "direct twin",
            "world": f"mujoco {cfg.task}",
            "expert": type(expert_cfg).__name__.removesuffix("Config"),
        },
        calibration=tele.calibration().to_dict(),
        status_interval_s=0.05,  # the done check below runs on the ticks
    )

    def prepare(index: int) -> None:
        """Episode `index`'s scene and expert, set up before its recording starts, with the hand back
        at rest: the expert's plan takes 0.2-0.4 s, which, recorded, would begin the demonstration
        with that much more idle hand than the board-less ones have."""
        wait_until(lambda: at(hand, rest, 0.3), 2.0)
        rng = np.random.default_rng(DEMO_SEED + cfg.seed * 1000 + index)
        world.reset(rng, joints_mm=rest)
        expert = expert_cfg.make(world, rng, rest)
        state["next"] = (index, expert, bool(getattr(task, "near_start", False)))

    with stage_progress(con) as bar:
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
                if home.update(state["expert"].done and at(hand, rest, 0.3), time.monotonic()):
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

        if isinstance(task, BlockSlide):
            task.near_start_p = cfg.near_start_p
        try:
            prepare(0)
            result = RecordingSession(
                session_cfg, deltahand=hand, telehand=tele, cameras=[cam], keys=keys, on_status=show
            ).run()
        finally:
            if isinstance(task, BlockSlide):
                task.near_start_p = 0.0  # evaluation resets are the task's own
        bar.update(bar_task, completed=len(result.saved))
    return result, expert_ok


def recordings_to_train_on(recorded: list[Path], ok: list[bool], out: Path, keep_failed: bool) -> Path:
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
