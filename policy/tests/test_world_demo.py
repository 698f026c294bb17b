"""The CI smoke version of the world main job (tilde_policy.world_demo): 1 demonstration through the
virtual rig and twin mode, 1 training step, 1 closed-loop evaluation episode; every stage's artefact
is checked (the figures of a real run are in docs, not asserted here)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import av
import numpy as np
import pytest

from tilde_policy.config.configuration_pipeline import DemoConfig
from tilde_policy.pipeline.rig import HeldFor
from tilde_policy.pipeline.run import evaluate_checkpoint, run_demo
from tilde_policy.pipeline.train import policy_configs
from tilde_sdk.dataset import ReplayBuffer
from tilde_sdk.recorder import load_episode
from tilde_sdk.recorder.episode_format import JOINT_STATE
from tilde_sdk.world.tasks.block_slide import BlockSlideExpertConfig


def test_world_demo_smoke(tmp_path: Path) -> None:
    # Seed 0's expert is home after ~3.5 s: the 6 s episode ends done_hold_s later, by the "next" key.
    cfg = DemoConfig(n_demos=1, train_steps=1, n_eval=1, episode_time_s=6.0, reset_time_s=0.5, eval_time_s=1.5,
                     n_videos=1, done_hold_s=0.5)  # fmt: skip
    res = run_demo(tmp_path / "out", cfg)

    # 1 demonstration, recorded complete, with the world's camera, ended once the expert was home
    assert len(res.recorded) == 1 and res.expert_success == [True]
    with load_episode(res.recorded[0]) as ep:
        assert ep.meta.get("complete", True)
        streams = ep.meta.get("rates", {}).get("streams", {})
        assert {"joint_state", "sliders", "cam_in_hand"} <= set(streams)
        assert ep.meta["end_reason"] == "key next" and ep.meta["duration_s"] < 5.5
        js = ep.stream(JOINT_STATE)
        home = np.abs(js["position_um"][-5:] / 1000.0 - BlockSlideExpertConfig().rest_joints()).max()
        assert home <= 0.3, f"the episode ended with the hand {home:.2f} mm from home"

    # the dataset: 20 Hz steps with in-hand images from the world (not blank)
    assert res.dataset is not None and res.dataset_steps > 0
    rb = ReplayBuffer(res.dataset)
    assert rb.n_episodes == 1
    img_key = next(k for k in sorted(rb.keys()) if "in_hand" in k)
    imgs = np.asarray(rb[img_key])
    assert imgs.shape[1:3] == cfg.image_size or imgs.shape[-2:] == cfg.image_size
    assert imgs.std() > 5.0  # a rendered scene, not a constant frame

    # a checkpoint, an evaluation with a success boolean, a readable mp4 and a plot
    assert res.checkpoint is not None and res.checkpoint.exists()
    assert len(res.evaluation) == 1 and isinstance(res.evaluation[0].success, bool)
    assert res.video is not None
    with av.open(str(res.video)) as c:
        n = sum(1 for _ in c.decode(video=0))
    assert n > 5
    assert res.plot is not None and res.plot.stat().st_size > 1000
    # the demonstrations' plots (desired against actual) with the paper's mapping error
    assert len(res.mapping_error_mm) == 1 and 0.0 <= res.mapping_error_mm[0] < 5.0
    assert any((res.out / "plots").rglob("*.png"))
    summary = json.loads((res.out / "summary.json").read_text())
    assert 0.0 <= summary["success_rate"] <= 1.0

    # --checkpoint: the same checkpoint evaluated again on a fresh hand and world, nothing retrained
    again = evaluate_checkpoint(res.checkpoint, tmp_path / "again", cfg)
    assert len(again.evaluation) == 1 and again.evaluation[0].seed == res.evaluation[0].seed
    assert json.loads((tmp_path / "again" / "summary.json").read_text())["checkpoint"] == str(res.checkpoint)


def test_demo_config_rejects_a_near_start_share_outside_0_1() -> None:
    for bad in (-0.2, 1.2):
        with pytest.raises(ValueError, match="near_start_p must be in"):
            DemoConfig(near_start_p=bad)


def test_chunks_execute_longer_than_the_training_windows_need() -> None:
    """The policy executes n_action_steps of each chunk, while the training windows keep the
    shorter window_action_steps of real actions (longer ones add windows padded with the hand at
    rest, which taught the policy to stop)."""
    cfg = DemoConfig()
    policy, data = policy_configs(Path("unused.zarr"), cfg)
    assert (policy.n_action_steps, data.n_action_steps) == (cfg.n_action_steps, cfg.window_action_steps)
    assert cfg.window_action_steps < cfg.n_action_steps <= cfg.horizon - cfg.n_obs_steps + 1


def test_held_for_needs_the_condition_unbroken_for_the_hold() -> None:
    held = HeldFor(1.0)
    assert not held.update(True, 0.0) and not held.update(True, 0.9)
    assert not held.update(False, 0.95)  # a break starts the count again
    assert not held.update(True, 1.0) and not held.update(True, 1.9)
    assert held.update(True, 2.0)
    never = HeldFor(math.inf)
    assert not any(never.update(True, t) for t in (0.0, 1e6))


def test_demo_config_rejects_a_hold_outside_the_episode() -> None:
    for bad in (-1.0, 6.0):
        with pytest.raises(ValueError, match="done_hold_s must be None or in"):
            DemoConfig(episode_time_s=6.0, done_hold_s=bad)
    assert DemoConfig(done_hold_s=None).done_hold_s is None


def test_world_demo_runs_an_in_hand_task_with_its_recipe(tmp_path: Path) -> None:
    """`make demo TASK=cap_twist` at toy sizes: the Cap Twist expert through the rig, the recipe's
    96x128 frames stored and its 80x96 crop trained on from a (toy) scene reader, the task's error scored."""
    from dataclasses import replace

    from tilde_policy.config.configuration_reader import ReaderConfig
    from tilde_policy.config.configuration_recipes import RECIPES
    from tilde_policy.runner import load_policy

    base = DemoConfig(n_demos=1, train_steps=1, n_eval=1, n_videos=0, done_hold_s=0.5)
    cfg = replace(RECIPES["cap_twist"].demo_config(base), eval_time_s=1.5)
    assert cfg.reader is not None
    cfg = replace(cfg, reader=ReaderConfig(n_scenes=8, n_test=4, steps=2, batch_size=4))
    res = run_demo(tmp_path / "out", cfg)
    assert (res.out / "train" / "reader.pt").is_file()  # trained on the rig's demonstrations' poses
    assert len(res.recorded) == 1 and res.expert_success == [True]
    with load_episode(res.recorded[0]) as ep:
        assert str(ep.meta["task"]).startswith("cap_twist: ")
    assert res.dataset is not None
    rb = ReplayBuffer(res.dataset)
    assert np.asarray(rb[next(k for k in sorted(rb.keys()) if "in_hand" in k)]).shape[1:3] == (96, 128)
    assert res.checkpoint is not None and load_policy(res.checkpoint).policy.config.image_size == (80, 96)
    (scored,) = res.evaluation
    assert isinstance(scored.success, bool) and 0.0 <= scored.error < 180.0 and scored.best_error <= scored.error
    summary = json.loads((res.out / "summary.json").read_text())
    assert summary["config"]["task"] == "cap_twist" and "error" in summary["evaluation"][0]
