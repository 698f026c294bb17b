"""The evaluation suite's machinery (tilde_policy.evaluation): demonstrations and rollouts in the world
without boards, a study's table written into docs/results.md between its markers."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from tilde_policy.config.configuration_pipeline import DemoConfig
from tilde_policy.evaluation import suite
from tilde_policy.evaluation.__main__ import main as evaluation_main
from tilde_policy.evaluation.direct import Actuators, DirectConfig, record_direct, rollout
from tilde_policy.evaluation.suite import (
    Arm,
    Score,
    SuiteConfig,
    arm_key,
    code_digest,
    dagger,
    demo_prefix,
    table,
    train_and_score,
    write_results,
)
from tilde_policy.runner import load_policy, set_action_steps
from tilde_sdk.dataset import ReplayBuffer
from tilde_sdk.world import BlockSlide, World
from tilde_sdk.world.tasks.block_slide import BlockSlideExpert, BlockSlideExpertConfig
from tilde_sdk.world.tasks.registry import TASK_SPECS, task_spec


def test_actuators_slew_and_clip_to_the_board_limits() -> None:
    a = Actuators(np.zeros(12), speed_mm_s=20.0)
    a.step(np.full(12, 5.0), 0.1)
    assert np.allclose(a.position, 2.0)  # 20 mm/s for 0.1 s
    for _ in range(20):
        a.step(np.full(12, 99.0), 0.1)
    assert np.allclose(a.position, 19.0)  # the stock board's TARGET_MAX_UM, as the firmware clips
    a.step(np.full(12, -5.0), 10.0)
    assert np.allclose(a.position, 1.0)


def test_direct_config_checks_the_tick_ratio() -> None:
    with pytest.raises(ValueError, match="whole multiple"):
        DirectConfig(control_hz=50.0, rate_hz=20.0)


def test_direct_demos_are_expert_episodes_in_the_replay_buffer_layout(tmp_path: Path) -> None:
    cfg = DirectConfig(episode_time_s=5.0)
    world = World(BlockSlide())
    d = record_direct(world, lambda w, r, s: BlockSlideExpert(w, r, start_joints_mm=s), 2, 0, tmp_path / "d.zarr",
                      BlockSlideExpertConfig().rest_joints(), cfg, keep_failed=True)  # fmt: skip
    assert len(d.success) == 2 and d.kept == 2 and all(d.success)  # the expert solves these resets
    rb = ReplayBuffer(d.path)
    assert rb.rate_hz == 20.0 and rb.cameras == ["in_hand"]
    assert list(rb.episode_lengths) == [100, 100]  # 5 s at 20 Hz
    ep = rb.get_episode(0)
    assert ep["img_in_hand"].shape == (100, 48, 64, 3) and ep["img_in_hand"].std() > 5.0
    # The state follows the action (the expert's command) with the actuators' lag, and moves.
    assert np.ptp(ep["state"], axis=0).max() > 5.0
    assert np.abs(ep["action"][1:] - ep["state"][1:]).max() < 5.0


def test_a_study_trains_scores_and_writes_its_table(tmp_path: Path) -> None:
    cfg = SuiteConfig(n_demos=2, n_eval=2, eval_time_s=1.0, out=tmp_path)
    cfg = replace(cfg, train=replace(cfg.train, train_steps=2, batch_size=4))
    data = record_direct(World(BlockSlide()), lambda w, r, s: BlockSlideExpert(w, r, start_joints_mm=s), 2, 0,
                         tmp_path / "block_slide_n2_s0.zarr", BlockSlideExpertConfig().rest_joints(),
                         DirectConfig(episode_time_s=3.0), keep_failed=True).path  # fmt: skip
    for arm in (Arm("dp"), Arm("bc", camera=False), Arm("ibc")):
        ckpt, s = train_and_score(arm, data, 2, cfg, 0, tmp_path / arm.policy, log=lambda _m: None)
        assert ckpt.exists() and s.episodes == 2 and s.n_demos == 2 and 0 <= s.successes <= 2
        assert np.isfinite(s.mean_error) and s.task == "block_slide"
        assert [e["seed"] for e in s.per_episode] == [100_000, 100_001]  # each episode's end, in order
        assert all({"success", "distance_mm", "tilt_deg"} <= e.keys() for e in s.per_episode)
        assert s.successes == sum(e["success"] for e in s.per_episode)
    lp = load_policy(ckpt)
    r = rollout(lp, World(BlockSlide()), 7, BlockSlideExpertConfig().rest_joints(), 0.5, keep_frames=True)
    assert isinstance(r.success, bool) and len(r.frames) == 5  # one per 0.1 s policy step
    assert r.correction is None

    # DAgger: the person (the expert) takes over from an untrained policy after 0.5 s and solves it;
    # the correction is recorded at 20 Hz from the takeover on.
    def person(w: World, r: np.random.Generator, s: np.ndarray) -> BlockSlideExpert:
        return BlockSlideExpert(w, r, BlockSlideExpertConfig(modes="pairs"), s)

    r = rollout(lp, World(BlockSlide()), 7, BlockSlideExpertConfig().rest_joints(), 6.5, takeover_s=0.5, expert=person)
    assert r.correction is not None and r.correction_success and r.success
    assert {k: v.shape[0] for k, v in r.correction.items()} == {"state": 120, "action": 120, "img_in_hand": 120}


def test_results_block_is_replaced_between_its_markers(tmp_path: Path) -> None:
    md = tmp_path / "results.md"
    md.write_text(
        "# Results\n\nintro\n\n<!-- study:ablation:block_slide -->\nold\n<!-- /study:ablation:block_slide -->\n\ntail\n"
    )
    scores = [Score("DP state+camera", 40, 0, 19, 20, 1.2, 300.0), Score("BC state only", 40, 0, 3, 20, 6.0, 50.0)]
    write_results("ablation", scores, "python -m tilde_policy.evaluation ablation", md)
    text = md.read_text()
    assert "old" not in text and text.startswith("# Results\n\nintro") and text.rstrip().endswith("tail")
    assert "| DP state+camera | 19/20 (95%) | 19/20 | 1.2 |" in text
    write_results("robustness", [replace(scores[0], condition="nominal")], "cmd", md)
    write_results("ablation", scores[:1], "cmd", md, task="cap_twist")  # its own block, the first one kept
    text = md.read_text()
    assert "<!-- study:robustness:block_slide -->" in text and "<!-- study:ablation:cap_twist -->" in text
    assert "mean angle error (deg)" in text and "| BC state only | 3/20 (15%) | 3/20 | 6.0 |" in text
    assert "| nominal | 19/20 (95%) | 1.2 |" in table("robustness", [replace(scores[0], condition="nominal")])


def test_the_cli_runs_a_whole_study_into_its_table(tmp_path: Path) -> None:
    """`python -m tilde_policy.evaluation ablation` end to end at toy sizes: six arms trained and
    scored, the table written (into a scratch copy, not docs/results.md), the figures in JSON."""
    md = tmp_path / "results.md"
    md.write_text(
        "# Results\n\n<!-- study:ablation:block_slide -->\n(not run yet)\n<!-- /study:ablation:block_slide -->\n"
    )
    args = [
        "ablation",
        "--demos",
        "2",
        "--eval",
        "1",
        "--train-steps",
        "1",
        "--out",
        str(tmp_path),
        "--results",
        str(md),
    ]
    assert evaluation_main(args) == 0
    text = md.read_text()
    assert "(not run yet)" not in text and "Command: `python -m tilde_policy.evaluation ablation --demos 2" in text
    for arm in ("DP state only", "DP state+camera", "BC state only", "BC state+camera", "IBC state only"):
        assert f"| {arm} | " in text
    assert len(json.loads((tmp_path / "block_slide" / "ablation.json").read_text())) == 6


def test_every_task_spec_builds_its_world_and_expert() -> None:
    """Each task the suite knows: its world builds (train and held-out objects), its expert starts from
    the rest pose, and its error figure is among the task's info()."""
    for name, spec in TASK_SPECS.items():
        for obj in (None, *spec.test_objects):
            world = World(spec.task(obj))
            rest = spec.rest()
            world.reset(np.random.default_rng(0), joints_mm=rest)
            expert = spec.expert()(world, np.random.default_rng(0), rest)
            assert np.asarray(expert.joints(0.0)).shape == (12,), name
            assert world.task is not None and np.isfinite(spec.error(world.task.info())), name
        demo_task = spec.demonstration_task()
        assert type(demo_task) is type(spec.task(None)), name
    # Block Slide's demonstrations are recorded as the main job records them (near starts); its
    # evaluation resets never start near the goal.
    demo, evaluation = task_spec("block_slide").demonstration_task(), task_spec("block_slide").task(None)
    assert isinstance(demo, BlockSlide) and isinstance(evaluation, BlockSlide)
    assert demo.near_start_p == DemoConfig().near_start_p > 0.0 and evaluation.near_start_p == 0.0
    with pytest.raises(ValueError, match="unknown task 'push_t'"):
        task_spec("push_t")
    with pytest.raises(ValueError, match="unknown task"):
        SuiteConfig(task="push_t")


def test_the_cli_runs_a_cap_twist_study(tmp_path: Path) -> None:
    md = tmp_path / "results.md"
    args = ["robustness", "--task", "cap_twist", "--demos", "1", "--eval", "1", "--train-steps", "1"]
    assert evaluation_main([*args, "--out", str(tmp_path), "--results", str(md)]) == 0
    text = md.read_text()
    assert "<!-- study:robustness:cap_twist -->" in text and "held-out object cap24" in text
    rows = json.loads((tmp_path / "cap_twist" / "robustness.json").read_text())
    assert len(rows) == 3 + len(TASK_SPECS["cap_twist"].test_objects) and all(r["task"] == "cap_twist" for r in rows)


def test_the_dagger_study_fine_tunes_on_kept_corrections(tmp_path: Path) -> None:
    """suite.dagger end to end at toy sizes: an untrained DP, the person taking over after 0.5 s on
    two new resets, their successful corrections recorded and the policy fine-tuned on them through
    `tilde-policy finetune`, then scored again on the same evaluation resets."""
    cfg = SuiteConfig(n_demos=1, n_eval=1, eval_time_s=6.0, out=tmp_path)
    cfg = replace(cfg, train=replace(cfg.train, train_steps=1, batch_size=4))
    before, ctl, after = dagger(cfg, n_rollouts=2, takeover_s=0.5, finetune_steps=2, log=lambda _m: None)
    assert before.condition == "before: 1 demonstrations" and before.episodes == ctl.episodes == after.episodes == 1
    assert ctl.condition == "control: no corrections, 2 fine-tuning steps on the demonstrations alone"
    assert after.condition.startswith("after: + ") and after.condition.endswith("2 fine-tuning steps")
    kept = int(after.condition.split("+ ")[1].split()[0])
    assert 1 <= kept <= 2
    corr = ReplayBuffer(tmp_path / "block_slide" / "dagger" / "corrections.zarr")
    assert corr.n_episodes == kept
    assert (tmp_path / "block_slide" / "dagger" / "dp_ft").is_dir()
    assert (tmp_path / "block_slide" / "dagger" / "dp_ctl").is_dir()


def test_an_arm_is_reused_only_with_the_same_key(tmp_path: Path) -> None:
    """A study cut off and run again (or extended by seeds) reads back the arms this code already
    trained and scored; anything in the key that differs, or `reuse=False`, trains again."""
    cfg = SuiteConfig(n_demos=1, n_eval=1, eval_time_s=1.0, out=tmp_path)
    cfg = replace(cfg, train=replace(cfg.train, train_steps=1, batch_size=4))
    data = demo_prefix(cfg, 1, 1, log=lambda _m: None)
    logs: list[str] = []
    ckpt, first = train_and_score(Arm("bc", camera=False), data, 1, cfg, 0, tmp_path / "bc", logs.append)
    mtime = (tmp_path / "bc" / "score.json").stat().st_mtime_ns
    again, second = train_and_score(Arm("bc", camera=False), data, 1, cfg, 0, tmp_path / "bc", logs.append)
    assert again == ckpt and second == first and "reused" in logs[-1]
    assert (tmp_path / "bc" / "score.json").stat().st_mtime_ns == mtime
    for other in (replace(cfg, n_eval=2), replace(cfg, reuse=False)):
        train_and_score(Arm("bc", camera=False), data, 1, other, 0, tmp_path / "bc", logs.append)
        assert "reused" not in logs[-1]
    key = arm_key(Arm("bc", camera=False), data, 1, cfg, 0)
    assert key["code"] == code_digest() and len(key["code"]) == 64
    assert arm_key(Arm("bc", camera=False), data, 1, cfg, 1) != key


def test_efficiency_sizes_are_nested_prefixes_of_the_largest_set(tmp_path: Path) -> None:
    cfg = SuiteConfig(n_demos=1, n_eval=1, out=tmp_path)
    full = ReplayBuffer(demo_prefix(cfg, 3, 3, seed=1, log=lambda _m: None))
    part = ReplayBuffer(demo_prefix(cfg, 2, 3, seed=1, log=lambda _m: None))
    assert full.n_episodes == 3 and part.n_episodes == 2 and part.rate_hz == full.rate_hz
    for i in range(2):
        a, b = full.get_episode(i), part.get_episode(i)
        assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
        assert part.episode_meta(i) == full.episode_meta(i)
    # A set that kept fewer than asked for (the 3-set passed off as a 5-set) fails, not returns 3.
    d = tmp_path / "data"
    (d / "block_slide_n3_s1_48x64.zarr").rename(d / "block_slide_n5_s1_48x64.zarr")
    key = json.loads((d / "block_slide_n3_s1_48x64.zarr.key.json").read_text())
    (d / "block_slide_n5_s1_48x64.zarr.key.json").write_text(json.dumps({**key, "n": 5}))
    with pytest.raises(ValueError, match="fewer than the 4 asked for"):
        demo_prefix(cfg, 4, 5, seed=1, log=lambda _m: None)


def test_demonstrations_are_recorded_again_when_their_key_differs(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A set is reused only with the key it was written with (task, n, seed, recording config, the
    code's digest): changed code (an expert edited since) or a set without a key records it again,
    and the nested subsets follow the set they come from."""
    cfg = SuiteConfig(n_demos=1, n_eval=1, out=tmp_path)
    logs: list[str] = []
    sub = demo_prefix(cfg, 1, 2, log=logs.append)
    full = tmp_path / "data" / "block_slide_n2_s0_48x64.zarr"
    assert sum("demos:" in m for m in logs) == 1
    assert json.loads((tmp_path / "data" / (full.name + ".key.json")).read_text())["code"] == code_digest()
    stamps = {p: p.stat().st_mtime_ns for p in (full, sub)}
    demo_prefix(cfg, 1, 2, log=logs.append)
    assert sum("demos:" in m for m in logs) == 1 and {p: p.stat().st_mtime_ns for p in stamps} == stamps
    demo_prefix(replace(cfg, direct=replace(cfg.direct, joint_noise_mm=0.3)), 1, 2, log=logs.append)
    assert sum("demos:" in m for m in logs) == 2  # another recording config
    monkeypatch.setattr(suite, "code_digest", lambda: "other code")
    key_before = (tmp_path / "data" / (sub.name + ".key.json")).read_text()
    demo_prefix(cfg, 1, 2, log=logs.append)
    assert sum("demos:" in m for m in logs) == 3
    assert (tmp_path / "data" / (sub.name + ".key.json")).read_text() != key_before  # the subset is cut again
    (tmp_path / "data" / (full.name + ".key.json")).unlink()  # data from before keys: not trusted
    demo_prefix(cfg, 1, 2, log=logs.append)
    assert sum("demos:" in m for m in logs) == 4 and ReplayBuffer(sub).n_episodes == 1


def test_the_seeds_study_pools_training_seeds_and_rescores_other_horizons(tmp_path: Path) -> None:
    """`seeds` end to end at toy sizes through the CLI: each training seed on its own demonstrations,
    recorded at --frames, trained on the --crop, scored as trained and again at --exec; the table
    pools the seeds per horizon. A second run reads every arm and re-score back."""
    md = tmp_path / "results.md"
    args = ["seeds", "--frames", "24", "32", "--crop", "16", "24", "--set", "batch_size=4", "n_action_steps=6"]
    args += ["--demos", "1", "--eval", "1", "--train-steps", "1", "--seeds", "2", "--exec", "3", "6"]
    args += ["--out", str(tmp_path), "--results", str(md)]
    assert evaluation_main(args) == 0
    rows = json.loads((tmp_path / "block_slide" / "seeds.json").read_text())
    trained = "6 (as trained)"
    assert [(r["condition"], r["seed"]) for r in rows] == [(trained, 0), (trained, 1), ("3", 0), ("3", 1)]
    assert "| 6 (as trained) | " in md.read_text() and "| 3 | " in md.read_text()
    frames = ReplayBuffer(tmp_path / "data" / "block_slide_n1_s1_24x32.zarr").get_episode(0)["img_in_hand"]
    assert frames.shape[1:] == (24, 32, 3)
    (run,) = (tmp_path / "block_slide" / "seeds").glob("*/s1")  # under the configuration's digest
    saved = json.loads((run / "score_exec3.json").read_text())
    assert saved["key"]["action_steps"] == 3 and saved["key"]["seed"] == 1
    lp = load_policy(saved["checkpoint"])
    assert lp.policy.config.image_size == (16, 24) and lp.policy.config.n_action_steps == 6
    stamps = {p: p.stat().st_mtime_ns for p in (tmp_path / "block_slide" / "seeds").rglob("score*.json")}
    assert len(stamps) == 4
    assert evaluation_main(args) == 0
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps  # all reused
    with pytest.raises(SystemExit, match="num_keypoint"):
        evaluation_main(["seeds", "--set", "num_keypoint=3"])
    with pytest.raises(SystemExit, match="takes a int"):
        evaluation_main(["seeds", "--set", "num_keypoints=3.5"])
    with pytest.raises(SystemExit, match="does not fit"):
        evaluation_main(["seeds", "--frames", "24", "32", "--crop", "32", "32"])


def test_the_executed_steps_set_at_run_time_decide_how_often_a_chunk_is_asked_for(tmp_path: Path) -> None:
    cfg = SuiteConfig(n_demos=1, n_eval=1, out=tmp_path)
    cfg = replace(cfg, train=replace(cfg.train, train_steps=1, batch_size=4))
    ckpt, _ = train_and_score(Arm("dp"), demo_prefix(cfg, 1, 1, log=lambda _m: None), 1, cfg, 0, tmp_path / "dp")
    calls = []
    for n in (None, 4, 2):
        lp = set_action_steps(load_policy(ckpt), n)
        inner = lp.policy.predict_action
        count = [0]

        def counted(*a: object, _inner: object = inner, _count: list[int] = count, **k: object) -> object:
            _count[0] += 1
            return _inner(*a, **k)  # type: ignore[operator]

        lp.policy.predict_action = counted  # type: ignore[method-assign,assignment]
        rollout(lp, World(BlockSlide()), 7, BlockSlideExpertConfig().rest_joints(), 2.4)
        calls.append(count[0])
    assert calls == [2, 6, 12]  # 24 policy steps of 0.1 s: 12, 4 and 2 executed per chunk
    with pytest.raises(ValueError, match="horizon"):
        set_action_steps(load_policy(ckpt), 17)
    with pytest.raises(ValueError, match=">= 1"):
        set_action_steps(load_policy(ckpt), 0)


def test_each_tasks_recipe_is_a_suite_configuration() -> None:
    from tilde_policy.config.configuration_recipes import RECIPES, Recipe
    from tilde_policy.evaluation.suite import with_recipe

    assert set(RECIPES) == {"block_slide", "cap_twist", "shape_insert"}
    si = with_recipe(SuiteConfig(n_demos=7), RECIPES["shape_insert"])
    assert si.task == "shape_insert_one_mode" and si.n_demos == 7
    assert si.direct.image_size == (96, 128) and si.train.image_size == (64, 96)
    assert si.spec.task(None).__class__ is task_spec("shape_insert").task(None).__class__  # the same task, scored
    bs = with_recipe(SuiteConfig(), RECIPES["block_slide"])
    assert bs.direct == SuiteConfig().direct and bs.train.image_size == SuiteConfig().train.image_size
    demo = RECIPES["cap_twist"].demo_config(DemoConfig())
    assert (demo.task, demo.frames, demo.image_size, demo.eval_time_s) == ("cap_twist", (96, 128), (80, 96), 10.0)
    assert demo.reader is not None and with_recipe(SuiteConfig(), RECIPES["cap_twist"]).train.reader == demo.reader
    assert si.train.reader is None  # Shape Insert's encoder learns from its demonstrations alone
    assert RECIPES["block_slide"].demo_config(DemoConfig()).eval_time_s == DemoConfig().eval_time_s
    with pytest.raises(ValueError, match="fit in the frames"):
        Recipe("cap_twist", (48, 64), (64, 96))
    with pytest.raises(ValueError, match="unknown task"):
        Recipe("push_t")
    with pytest.raises(SystemExit, match="no recipe for shape_insert_one_mode"):
        evaluation_main(["seeds", "--task", "shape_insert_one_mode", "--recipe"])
