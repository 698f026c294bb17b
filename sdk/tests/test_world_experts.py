"""The Block Slide scripted expert (tilde_sdk.world.tasks.block_slide), run in the world without boards:
joints rate-limited like the DeltaHand's actuators, success by the task's own check."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pytest

from tilde_sdk.world import BlockSlide, World
from tilde_sdk.world.tasks.block_slide import COMFORT_MARGIN_MM, BlockSlideExpert, BlockSlideExpertConfig
from tilde_sdk.world.tip_control import DECIDE_S, MAX_CALL_DT_S, run_in_world

N_RESETS = 20
# Measured (fixed goal, the default layout): 40/40 of seeds 0-39 with 6 s episodes (board limits
# 1-19 mm, replanning after two line-ups). Random goals
# (goal_xy_mm=None): 18/20 of seeds 0-19, 56/60 (93 %) of 0-59 with 8 s episodes; its failures are
# diagonal pushes to goals near the edge of reach, left 4-8 mm short. The bars sit below the measured
# figures, far above a mover that does not push the block where it should (0 %).
MIN_SUCCESS = 0.9
MIN_SUCCESS_RANDOM_GOAL = 0.8


def test_block_slide_expert_succeeds_on_random_resets() -> None:
    w = World(BlockSlide())
    results = [
        run_in_world(w, np.random.default_rng(s), BlockSlideExpertConfig(), duration_s=7.0) for s in range(N_RESETS)
    ]
    rate = sum(ok for ok, _ in results) / N_RESETS
    modes = {e.mode_name for _, e in results}
    assert rate >= MIN_SUCCESS, rate
    # Multimodal: a pair, either finger alone (which one depends on the block and the draw).
    assert {"pair-0-3", "single-0", "single-3"} <= modes, modes


def test_expert_draws_pushes_with_reach_to_spare_first() -> None:
    """Resets where a single finger reaches the goal with 3-4 mm to spare and a pair with 10 or more:
    the expert drew the single finger (trained policies then ran a joint into its limit there); now
    it pushes with a mode that has COMFORT_MARGIN_MM to spare."""
    w = World(BlockSlide())
    rest = BlockSlideExpertConfig().rest_joints()
    for seed in (100_018, 100_030, 100_035):
        rng = np.random.default_rng(seed)
        w.reset(rng, joints_mm=rest)
        ex = BlockSlideExpert(w, rng, start_joints_mm=rest)
        spare = {m.name: ex.spare_reach_mm(m) for m in ex._candidates()}
        assert any(0.0 <= v < COMFORT_MARGIN_MM for v in spare.values()), spare  # a tight mode is there
        assert spare[ex.plan[-1][0].name] >= COMFORT_MARGIN_MM, (seed, ex.mode_name, spare)


def test_block_slide_expert_with_random_goals() -> None:
    w = World(BlockSlide(goal_xy_mm=None))
    results = [
        run_in_world(w, np.random.default_rng(s), BlockSlideExpertConfig(), duration_s=8.0) for s in range(N_RESETS)
    ]
    rate = sum(ok for ok, _ in results) / N_RESETS
    modes = {e.mode_name for _, e in results}
    assert rate >= MIN_SUCCESS_RANDOM_GOAL, rate
    assert len(modes) >= 4  # several finger choices and hand-overs across resets


def test_expert_is_repeatable_and_noisy() -> None:
    w = World(BlockSlide())
    rest = BlockSlideExpertConfig().rest_joints()
    w.reset(np.random.default_rng(7), joints_mm=rest)
    a = BlockSlideExpert(w, np.random.default_rng(1), start_joints_mm=rest)
    b = BlockSlideExpert(w, np.random.default_rng(1), start_joints_mm=rest)
    c = BlockSlideExpert(w, np.random.default_rng(2), start_joints_mm=rest)
    assert a.mode_name == b.mode_name and a.push_z == b.push_z
    assert (a.push_z, a.push_speed) != (c.push_z, c.push_speed)
    pose = a.pose(0.0)
    assert len(pose) == 12 and all(0.0 <= v <= 20.0 for v in pose)


def test_expert_ends_back_at_the_rest_pose() -> None:
    """After the push the hand goes home: "done" must not look like a push in progress."""
    w = World(BlockSlide())
    ok, expert = run_in_world(w, np.random.default_rng(3), BlockSlideExpertConfig(), duration_s=7.0)
    assert ok and expert.done
    assert np.abs(expert.joints(7.0) - BlockSlideExpertConfig().rest_joints()).max() < 0.3
    assert w.success()  # going home did not disturb the block


def _commands(calls_per_step: int, seed: int = 5) -> tuple[npt.NDArray[np.float64], int]:
    """The expert's command at each 40 Hz world step when asked `calls_per_step` times per step
    (evenly spaced), and its realigns."""
    w = World(BlockSlide())
    rest = BlockSlideExpertConfig().rest_joints()
    rng = np.random.default_rng(seed)
    w.reset(rng, joints_mm=rest)
    e = BlockSlideExpert(w, rng, start_joints_mm=rest)
    dt, joints, out = DECIDE_S, rest.copy(), []
    for k in range(int(5.0 / dt)):
        for c in range(calls_per_step):
            want = e.joints(k * dt + c * dt / calls_per_step)
        joints += np.clip(want - joints, -28.0 * dt, 28.0 * dt)
        w.set_joints(joints)
        w.step(dt)
        out.append(want)
    return np.array(out), e.realigns


def test_the_expert_decides_at_its_own_rate_whatever_the_callers() -> None:
    """Asked five times per world step (the rig's scripted operator calls at ~200 Hz, its world steps
    at 50 Hz) the expert commands exactly what it commands asked once per step. Deciding at every
    call, it re-decided on a block that had not moved since and realigned and replanned about twice
    as often, so the rig's demonstrations pushed unlike the board-less ones."""
    once, realigns_once = _commands(1)
    often, realigns_often = _commands(5)
    np.testing.assert_array_equal(once, often)
    assert realigns_once == realigns_often
    assert np.abs(once - BlockSlideExpertConfig().rest_joints()).max() > 5.0  # it pushed


def test_a_late_caller_falls_behind_rather_than_jumps() -> None:
    """A call 0.5 s after the last (a starved thread) moves the command by at most MAX_CALL_DT_S of
    travel, not 0.5 s of it."""
    w = World(BlockSlide())
    rest = BlockSlideExpertConfig().rest_joints()
    rng = np.random.default_rng(2)
    w.reset(rng, joints_mm=rest)
    e = BlockSlideExpert(w, rng, start_joints_mm=rest)
    e.joints(0.0)
    before = e.joints(e.delay + 0.1)  # approaching
    after = e.joints(e.delay + 0.6)
    bound = max(e.approach_speed, e.push_speed) * (MAX_CALL_DT_S + 1e-9)
    tips = np.linalg.norm(e.kin.fk(after) - e.kin.fk(before), axis=-1)
    assert 0.0 < tips.max() <= bound + 1e-6


def test_the_push_slows_down_over_its_last_millimetres() -> None:
    """Fast far from the goal, at most `final_speed_mm_s` (plus the lateral wobble's share) within
    a mm of where the push ends: a policy's open-loop timing error then costs little distance."""
    w = World(BlockSlide())
    rest = BlockSlideExpertConfig().rest_joints()
    rng = np.random.default_rng(4)
    w.reset(rng, joints_mm=rest)
    e = BlockSlideExpert(w, rng, start_joints_mm=rest)
    dt, joints = 0.02, rest.copy()
    near: list[float] = []
    far: list[float] = []
    for k in range(int(6.0 / dt)):
        before = e._cmd.copy()
        phase = e.phase
        joints += np.clip(e.joints(k * dt) - joints, -28.0 * dt, 28.0 * dt)
        w.set_joints(joints)
        w.step(dt)
        if phase == "push" and e.phase == "push":
            centre, _ = e._block()
            dist = float(np.linalg.norm(e.goal - centre))
            speed = float(np.max(np.linalg.norm(e._cmd - before, axis=-1))) / dt
            (near if dist < e.stop + 1.0 else far if dist > e.stop + e.c.slow_within_mm else []).append(speed)
    assert far and near
    assert max(far) > 0.9 * e.push_speed > 2.0 * e.c.final_speed_mm_s
    assert float(np.median(near)) <= e.c.final_speed_mm_s * 1.4


def test_an_early_stop_is_finished_by_a_retry() -> None:
    """With `early_stop_p` 1 the first push ends 4.5-8 mm short and the hand goes home; at rest the
    expert sees the block short of the goal, plans again and finishes: demonstrations of the
    correction a policy that stopped short needs."""
    w = World(BlockSlide())
    cfg = BlockSlideExpertConfig(early_stop_p=1.0)
    rest = cfg.rest_joints()
    dt, wins = 0.02, 0
    for seed in range(6):
        rng = np.random.default_rng(seed)
        w.reset(rng, joints_mm=rest)
        e = BlockSlideExpert(w, rng, cfg, rest)
        assert e.early_stop is not None and 4.5 <= e.early_stop <= 8.0
        joints, phases, at_rest = rest.copy(), [e.phase], None
        for k in range(int(8.0 / dt)):
            joints += np.clip(e.joints(k * dt) - joints, -28.0 * dt, 28.0 * dt)
            w.set_joints(joints)
            w.step(dt)
            if phases[-1] == "home" and e.phase == "approach":
                at_rest = float(np.linalg.norm(e.goal - e._block()[0]))
            if e.phase != phases[-1]:
                phases.append(e.phase)
        assert e.retries == 1 and at_rest is not None, phases
        assert e.c.retry_mm < at_rest <= e.early_stop + 0.5  # it went home short of the goal, then came back
        assert phases.index("home") < len(phases) - 1 - phases[::-1].index("push")
        wins += w.success()
    assert wins >= 5


def test_no_early_stop_by_default() -> None:
    w = World(BlockSlide())
    ok, e = run_in_world(w, np.random.default_rng(5), BlockSlideExpertConfig(), duration_s=7.0)
    assert ok and e.early_stop is None and e.retries == 0


def test_near_starts_begin_short_of_the_goal_and_the_expert_finishes_them() -> None:
    """`near_start_p` 1: every reset puts the block 4.5-8 mm short of the goal, on the line from where
    it would have started, and the expert pushes it home from the rest pose."""
    task = BlockSlide(near_start_p=1.0)
    w, wins = World(task), 0
    for seed in range(5):
        ok, _e = run_in_world(w, np.random.default_rng(seed), BlockSlideExpertConfig(), duration_s=6.0)
        d = float(np.hypot(*(task.start_mm - task.goal_mm)))
        assert 4.5 <= d <= 8.0, d
        wins += ok
    assert wins >= 4


def test_near_start_is_off_by_default_and_leaves_the_resets_as_they_were() -> None:
    a, b = World(BlockSlide()), World(BlockSlide(near_start_p=0.0))
    for seed in range(3):
        a.reset(np.random.default_rng(seed))
        b.reset(np.random.default_rng(seed))
        assert np.array_equal(a.task.start_mm, b.task.start_mm)  # type: ignore[union-attr]
        assert float(np.hypot(*(a.task.start_mm - a.task.goal_mm))) > 8.0  # type: ignore[union-attr]
    for bad in (-0.1, 1.5):
        with pytest.raises(ValueError, match="near_start_p"):
            BlockSlide(near_start_p=bad)
