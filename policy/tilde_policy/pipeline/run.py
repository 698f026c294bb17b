"""The main job's stages chained: `run_demo` (bring-up, demonstrations, dataset, training, closed-loop
evaluation, figures) and `evaluate_checkpoint` (stage 4 and the figures alone), each writing every
artefact and a summary.json under its output folder."""

from __future__ import annotations

import json
import shutil
import time
from dataclasses import asdict
from pathlib import Path

import torch
from rich.console import Console

from tilde_policy.config.configuration_pipeline import DemoConfig
from tilde_policy.pipeline.evaluate import evaluate_on_hand
from tilde_policy.pipeline.outputs import write_episode_plots, write_plot, write_video
from tilde_policy.pipeline.record import record_demos, recordings_to_train_on
from tilde_policy.pipeline.results import DemoResult
from tilde_policy.pipeline.rig import measured, rig_and_world
from tilde_policy.pipeline.train import train_policy
from tilde_sdk.dataset import BuildConfig, ReplayBuffer, build_replay_buffer
from tilde_sdk.twin import engage
from tilde_sdk.world import World
from tilde_sdk.world.tasks.registry import task_spec


def _error_axis(cfg: DemoConfig, world: World) -> tuple[str, float | None]:
    """The plot's error label (the registry's) and the task's tolerance on it, where it has one."""
    return task_spec(cfg.task).error_label.removeprefix("mean "), getattr(world.task, "tolerance_mm", None)


def _fresh(out: Path) -> None:
    """At most two torch threads (the two cores), and `out` emptied."""
    torch.set_num_threads(max(1, min(2, torch.get_num_threads())))
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)


def run_demo(out: Path, cfg: DemoConfig | None = None, con: Console | None = None) -> DemoResult:
    """The whole main job; every stage's artefact lands under `out` (removed first). The rig is shut
    down while the policy trains: its two simulators, the world and the camera would take half the
    two cores from training."""
    cfg = cfg if cfg is not None else DemoConfig()
    con = con if con is not None else Console(highlight=False)
    _fresh(out)
    res = DemoResult(out)
    losses: list[tuple[int, float]] = []
    t_all = time.perf_counter()
    spec = task_spec(cfg.task)
    rest = spec.rest()

    con.print("[bold][1/5][/] virtual rig (simavr TeleHand ⇄ twin UART ⇄ virtual DeltaHand) and the MuJoCo world")
    t = time.perf_counter()
    world = World(spec.task(None))
    with rig_and_world(out / "rig", world) as (rig, tele, hand, follower, cam):
        # Engage needs the sliders near the DeltaHand's pose; then the sliders glide to the rest pose.
        start = measured(hand, rest)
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

    crop = "" if cfg.frames == cfg.image_size else f", the encoder's {cfg.image_size[0]}x{cfg.image_size[1]} crop"
    con.print(f"[bold][3/5][/] dataset at 20 Hz ({cfg.frames[0]}x{cfg.frames[1]} images{crop}), compact DP training")
    t = time.perf_counter()
    train_root = recordings_to_train_on(res.recorded, res.expert_success, out, cfg.keep_failed)
    built = build_replay_buffer(train_root, out / "dataset.zarr", BuildConfig(rate_hz=20.0, image_size=cfg.frames))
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

    until = "" if cfg.done_hold_s is None else " or until done (the task solved, hand home)"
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
    res.plot = write_plot(res.evaluation, losses, out / "evaluation.png", *_error_axis(cfg, world))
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
        f"      [bold]{cfg.task} success {res.success_rate:.0%} ({n_ok}/{len(res.evaluation)})[/] with "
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
    _fresh(out)
    res = DemoResult(out, checkpoint=ckpt)
    t = time.perf_counter()
    con.print(f"[bold]evaluation[/] of {ckpt}: {cfg.n_eval} episodes of {cfg.eval_time_s:g} s through the runner")
    world = World(task_spec(cfg.task).task(None))
    res.evaluation, videos = evaluate_on_hand(ckpt, out, world, cfg, con)
    res.times_s["evaluate"] = time.perf_counter() - t
    if videos:
        res.video = write_video(videos, out / "evaluation.mp4")
    res.plot = write_plot(res.evaluation, [], out / "evaluation.png", *_error_axis(cfg, world))
    summary = {"checkpoint": str(ckpt), "config": asdict(cfg), "success_rate": res.success_rate,
               "evaluation": [asdict(e) for e in res.evaluation], "times_s": res.times_s}  # fmt: skip
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=str))
    n_ok = sum(e.success for e in res.evaluation)
    con.print(f"      [bold]{cfg.task} success {res.success_rate:.0%} ({n_ok}/{len(res.evaluation)})[/]; {out}")
    return res
