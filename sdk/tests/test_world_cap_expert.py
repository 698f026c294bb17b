"""The Cap Twist scripted expert (tilde_sdk.world.tasks.cap_twist), run in the world without boards:
joints rate-limited like the DeltaHand's actuators, success by the task's own check."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tilde_sdk.world import CapTwist, World
from tilde_sdk.world.tasks.cap_twist import MODES, CapTwistExpert, CapTwistExpertConfig
from tilde_sdk.world.tip_control import run_in_world

N_RESETS = 20
N_RESETS_HELD_OUT = 8
DURATION_S = 7.0
# Measured: 40/40 of seeds 0-39 on cap30 with 7 s episodes, and 40/40 on each of cap24, cap38 and
# hexcap32 (final error at most 3.6 deg of the 10 allowed; back at rest 2.3-5.0 s in). The bars sit
# below that, far above a hand that does not turn the cap (0 %: the targets are 30-60 deg).
MIN_SUCCESS = 0.9
MIN_SUCCESS_HELD_OUT = 0.75


def _run(world: World, expert: CapTwistExpert, start: np.ndarray, duration_s: float, dt: float = 0.02) -> None:
    """Drive an already reset world with `expert`, joints rate-limited at 28 mm/s."""
    joints = start.copy()
    for k in range(round(duration_s / dt)):
        joints += np.clip(expert.joints(k * dt) - joints, -28.0 * dt, 28.0 * dt)
        world.set_joints(joints)
        world.step(dt)


def test_cap_expert_succeeds_on_random_resets() -> None:
    w = World(CapTwist())
    results = [run_in_world(w, np.random.default_rng(s), CapTwistExpertConfig(), DURATION_S) for s in range(N_RESETS)]
    rate = sum(ok for ok, _ in results) / N_RESETS
    assert rate >= MIN_SUCCESS, rate
    # Multimodal: both pairs across the hand and the four-finger grip, drawn per episode.
    assert {e.mode_name for _, e in results} == set(MODES)
    # The turn needs a regrasp in some episodes (stroke 26-40 deg, target 30-60), not in others.
    assert {1, 2} <= {e.strokes for _, e in results}
    assert all(e.done for _, e in results)


@pytest.mark.parametrize("index", range(len(CapTwist.objects("test"))))
def test_cap_expert_on_held_out_caps(index: int) -> None:
    obj = CapTwist.objects("test")[index]
    w = World(CapTwist(obj))
    results = [
        run_in_world(w, np.random.default_rng(s), CapTwistExpertConfig(), DURATION_S) for s in range(N_RESETS_HELD_OUT)
    ]
    rate = sum(ok for ok, _ in results) / N_RESETS_HELD_OUT
    assert rate >= MIN_SUCCESS_HELD_OUT, (obj.name, rate)


def test_cap_expert_is_repeatable_and_noisy() -> None:
    w = World(CapTwist())
    rest = CapTwistExpertConfig().rest_joints()
    w.reset(np.random.default_rng(7), joints_mm=rest)
    a = CapTwistExpert(w, np.random.default_rng(1), start_joints_mm=rest)
    b = CapTwistExpert(w, np.random.default_rng(1), start_joints_mm=rest)
    c = CapTwistExpert(w, np.random.default_rng(2), start_joints_mm=rest)
    assert a.mode_name == b.mode_name and (a.depth, a.stroke, a.twist_speed) == (b.depth, b.stroke, b.twist_speed)
    assert (a.depth, a.stroke, a.twist_speed) != (c.depth, c.stroke, c.twist_speed)
    # The same rng and world state give the same commands (the world does not move here).
    for t in np.arange(0.0, 1.5, 0.02):
        assert np.array_equal(a.joints(float(t)), b.joints(float(t)))
    pose = a.pose(1.5)
    assert len(pose) == 12 and all(1.0 <= v <= 19.0 for v in pose)  # the board's target limits


def test_cap_expert_ends_at_the_done_pose() -> None:
    """After the turn the hand goes to the done pose: "done" must look like neither a grip in
    progress nor the start (the rest pose, every joint 5 mm further out); done_z_mm None: the rest pose."""
    c = CapTwistExpertConfig()
    done, rest = c.done_joints(), c.rest_joints()
    assert np.allclose(done - rest, 5.0, atol=0.05)
    assert np.allclose(CapTwistExpertConfig(done_z_mm=None).done_joints(), rest)
    w = World(CapTwist())
    ok, expert = run_in_world(w, np.random.default_rng(3), c, DURATION_S)
    assert ok and expert.done and expert.done_at_s is not None and expert.done_at_s < DURATION_S - 1.0
    assert np.abs(expert.joints(DURATION_S) - done).max() < 0.3
    assert np.abs(w.joints_mm - done).max() < 0.3
    assert not w.tip_object_contacts()  # the tips let go of the cap
    assert w.success()  # going home did not disturb the cap


def test_cap_expert_done_z_is_checked() -> None:
    with pytest.raises(ValueError, match="done_z_mm"):
        CapTwistExpertConfig(done_z_mm=-20.0)


def test_cap_expert_is_closed_loop_on_the_cap_angle() -> None:
    """A cap already past its target is turned back (the stroke's sign follows the error)."""
    w = World(CapTwist())
    rest = CapTwistExpertConfig().rest_joints()
    w.reset(np.random.default_rng(5), joints_mm=rest)
    task = w.task
    assert isinstance(task, CapTwist)
    task.set_angle(task.target_rad + math.radians(30.0))
    expert = CapTwistExpert(w, np.random.default_rng(5), start_joints_mm=rest)
    _run(w, expert, rest, DURATION_S)
    assert expert.done and w.success(), task.info()
    assert task.turned_rad() < task.target_rad + math.radians(10.0)


def test_rest_pose_is_clear_of_every_cap() -> None:
    """The rest pose's tips clear each cap's outline anywhere within the reset's offset."""
    for obj in CapTwist.objects("train") + CapTwist.objects("test"):
        w = World(CapTwist(obj))
        tips = w.kinematics.fk(CapTwistExpertConfig().rest_joints())
        task = w.task
        assert isinstance(task, CapTwist)
        clearance = np.hypot(tips[:, 0], tips[:, 1]) - w.config.tip.radius_mm - obj.radius_mm - task.offset_mm
        assert clearance.min() > 3.0, (obj.name, clearance)


def test_an_out_of_reach_grip_is_made_shallower() -> None:
    """A grip depth no mode reaches (8 mm into the small cap's wall) is reduced until one does."""
    w = World(CapTwist(CapTwist.objects("test")[0]))
    config = CapTwistExpertConfig(depth_mm=(7.5, 8.0))
    ok, expert = run_in_world(w, np.random.default_rng(0), config, DURATION_S)
    assert expert.depth < 7.5 and ok


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"modes": ()}, "modes: empty"),
        ({"modes": ("pair-0-1",)}, "modes: unknown"),
        ({"depth_mm": (3.0, 2.0)}, "depth_mm: lo 3.0 > hi 2.0"),
        ({"gap_mm": (0.0, 4.0)}, r"gap_mm: .* is outside"),
        ({"stroke_deg": (20.0, math.nan)}, "stroke_deg: want a"),
        ({"twist_speed_mm_s": (0.0, 10.0)}, "twist_speed_mm_s"),
        ({"stroke_jitter_deg": 30.0}, "stroke_jitter_deg"),
        ({"finish_tol_deg": 0.0}, "finish_tol_deg"),
        ({"max_strokes": 0}, "max_strokes"),
        ({"retreat_mm": -1.0}, "retreat_mm"),
        ({"table_clear_mm": -0.5}, "table_clear_mm"),
    ],
)
def test_config_is_validated(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        CapTwistExpertConfig(**kwargs)  # type: ignore[arg-type]


def test_cap_expert_needs_a_cap_twist_world() -> None:
    from tilde_sdk.world import BlockSlide

    with pytest.raises(TypeError, match="CapTwist world"):
        CapTwistExpert(World(BlockSlide()), np.random.default_rng(0))
