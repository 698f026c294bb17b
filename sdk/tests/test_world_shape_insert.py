"""Shape Insert (tilde_sdk.world.tasks.shape_insert): the flower block and its hole in the physics, the
task's resets and success check, and the scripted expert alone in the world (no boards)."""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco's first import, which picks the GL backend
mujoco = pytest.importorskip("mujoco")

from tilde_sdk.world import BlockSlide, ObjectSpec, World  # noqa: E402
from tilde_sdk.world.tasks.shape_insert import (  # noqa: E402
    FlowerSpec,
    ShapeInsert,
    ShapeInsertExpert,
    ShapeInsertExpertConfig,
)
from tilde_sdk.world.tip_control import run_in_world  # noqa: E402

N_RESETS = 12
# Measured (default config, 9 s episodes, seeds 0-39; see the report in the module's history):
# flower5 40/40. The bar sits below that and far above a mover that does not insert (0 %).
MIN_SUCCESS = 0.8
ALL_OBJECTS = ShapeInsert.TRAIN_OBJECTS + ShapeInsert.TEST_OBJECTS


def settle(w: World, seconds: float = 1.0) -> None:
    mujoco.mj_forward(w.model, w.data)
    w.step(seconds)


def drop_at(w: World, task: ShapeInsert, dxy: tuple[float, float], dyaw: float) -> None:
    """The block 0.2 mm above the board, `dxy` mm and `dyaw` rad off the hole's pose, then 1 s."""
    top = task.depth_mm + 0.5 * task.flower.block_height_mm + 0.2
    task.place_block(task.hole_mm + np.asarray(dxy), task.hole_yaw + dyaw, z_mm=top)
    settle(w)


@pytest.fixture(scope="module")
def world() -> World:
    return World(ShapeInsert())


# ---- the model and the task -----------------------------------------------------------------------
def test_block_rests_on_the_board_outside_the_hole(world: World) -> None:
    task = world.task
    assert isinstance(task, ShapeInsert)
    world.reset(np.random.default_rng(0), joints_mm=ShapeInsertExpertConfig().rest_joints())
    before, yaw0, _ = task.block_pose()
    # The outline starts clear of the hole's (rejection sampling in reset).
    clear = task.flower.outer_radius_mm + task.hole_radius_mm
    assert float(np.hypot(*(before[:2] - task.hole_mm))) >= clear
    world.step(1.0)
    after, yaw1, tilt = task.block_pose()
    i = task.info()
    assert abs(i["sink_mm"]) < 0.1 and math.degrees(tilt) < 1.0  # on the board, flat
    assert float(np.linalg.norm(after - before)) < 0.3 and abs(yaw1 - yaw0) < 0.01  # and at rest
    assert not task.success()


@pytest.mark.parametrize("obj", ALL_OBJECTS, ids=lambda o: o.name)
def test_aligned_block_drops_in_and_a_misaligned_one_does_not(obj: FlowerSpec) -> None:
    """Every object's hole matches it: aligned (within the clearance and the chamfer's lead-in: 1 mm,
    a period off, 5 deg) it drops into the hole and the check holds; half a period off it stays on
    the board."""
    task = ShapeInsert(obj)
    w = World(task)
    for dxy, dyaw in (((0.0, 0.0), 0.0), ((1.0, 0.0), obj.period_rad), ((0.0, -0.6), math.radians(5.0))):
        drop_at(w, task, dxy, dyaw)
        i = task.info()
        assert task.success(), (obj.name, dxy, dyaw, i)
        assert i["sink_mm"] == pytest.approx(task.depth_mm, abs=0.1)
        assert i["xy_error_mm"] <= task.clearance_mm + 0.3
    drop_at(w, task, (0.0, 0.0), 0.5 * obj.period_rad)
    i = task.info()
    assert not task.success() and abs(i["sink_mm"]) < 0.2 and i["tilt_deg"] < 1.0, i
    assert abs(i["yaw_error_deg"]) == pytest.approx(math.degrees(0.5 * obj.period_rad), abs=0.5)


def test_success_needs_every_tolerance(world: World) -> None:
    task = world.task
    assert isinstance(task, ShapeInsert)
    drop_at(world, task, (0.0, 0.0), 0.0)
    assert task.success()
    # Lifted out of the hole (the same xy and yaw): not inserted.
    task.place_block(task.hole_mm, task.hole_yaw, z_mm=task.depth_mm + 0.5 * task.flower.block_height_mm)
    mujoco.mj_forward(world.model, world.data)
    assert task.info()["sink_mm"] == pytest.approx(0.0, abs=1e-6) and not task.success()
    # The yaw error is taken modulo the flower's symmetry, signed.
    assert math.degrees(task.yaw_error(task.hole_yaw + task.flower.period_rad + 0.1)) == pytest.approx(
        -math.degrees(0.1)
    )


def test_reset_is_repeatable_by_seed_and_random() -> None:
    a, b = World(ShapeInsert()), World(ShapeInsert())
    poses = []
    for seed in range(6):
        a.reset(np.random.default_rng(seed))
        b.reset(np.random.default_rng(seed))
        np.testing.assert_array_equal(a.data.qpos, b.data.qpos)
        task = a.task
        assert isinstance(task, ShapeInsert)
        pos, yaw, _ = task.block_pose()
        lo_x, hi_x = task.start_x_mm
        lo_y, hi_y = task.start_y_mm
        assert lo_x <= pos[0] <= hi_x and lo_y <= pos[1] <= hi_y
        poses.append((float(pos[0]), float(pos[1]), yaw))
    assert len(set(poses)) == len(poses)
    assert np.ptp([p[2] for p in poses]) > 1.0  # yaw varies widely


def test_objects_are_validated_and_held_out_ones_differ() -> None:
    train = {(o.petals, o.size_mm) for o in ShapeInsert.TRAIN_OBJECTS}
    test = {(o.petals, o.size_mm) for o in ShapeInsert.TEST_OBJECTS}
    assert test and not train & test
    assert {o.petals for o in ShapeInsert.TEST_OBJECTS} - {o.petals for o in ShapeInsert.TRAIN_OBJECTS}
    with pytest.raises(ValueError):
        FlowerSpec("bad", ring_radius_mm=9.0, petal_radius_mm=3.0, centre_radius_mm=4.0)  # not star-shaped
    with pytest.raises(ValueError):
        FlowerSpec("bad", petals=1)
    with pytest.raises(TypeError):
        ShapeInsert(ObjectSpec("cube", "box", (20.0, 20.0, 20.0)))  # type: ignore[arg-type]


# ---- the expert ---------------------------------------------------------------------------------------
def test_expert_inserts_the_block_on_random_resets() -> None:
    w = World(ShapeInsert())
    results = [
        run_in_world(w, np.random.default_rng(s), ShapeInsertExpertConfig(), duration_s=9.0) for s in range(N_RESETS)
    ]
    rate = sum(ok for ok, _ in results) / N_RESETS
    assert rate >= MIN_SUCCESS, (rate, [(e.mode_name, e.phase) for _, e in results])
    # Multimodal: both turn directions, several schedules, both placing pairs.
    names = [e.mode_name for _, e in results]
    assert {n.split("-")[0] for n in names} == {"cw", "ccw"}, names
    assert len({n.split(">")[0].split("-", 1)[1] for n in names}) >= 2, names
    assert {n.split(">")[1] for n in names} == {"pair-1-3", "pair-0-2"}, names
    assert all(e.done for _, e in results)


def test_expert_is_repeatable_noisy_and_ends_at_rest() -> None:
    w = World(ShapeInsert())
    c = ShapeInsertExpertConfig()
    rest = c.rest_joints()
    w.reset(np.random.default_rng(7), joints_mm=rest)
    a = ShapeInsertExpert(w, np.random.default_rng(1), start_joints_mm=rest)
    b = ShapeInsertExpert(w, np.random.default_rng(1), start_joints_mm=rest)
    d = ShapeInsertExpert(w, np.random.default_rng(2), start_joints_mm=rest)
    assert a.plan == b.plan and a.grasp_z == b.grasp_z
    assert (a.grasp_z, a.carry_speed, a.squeeze) != (d.grasp_z, d.carry_speed, d.squeeze)
    pose = a.pose(0.0)
    assert len(pose) == 12 and all(1.0 <= v <= 19.0 for v in pose)
    ok, e = run_in_world(w, np.random.default_rng(3), ShapeInsertExpertConfig(), duration_s=9.0)
    assert ok and e.done
    assert np.abs(e.joints(9.0) - rest).max() < 0.3  # back at the rest pose
    assert w.success()  # going home did not disturb the block


def test_expert_rejects_other_tasks_and_bad_configs() -> None:
    with pytest.raises(TypeError):
        ShapeInsertExpert(World(BlockSlide()), np.random.default_rng(0))
    bad_configs: list[dict[str, Any]] = [
        {"squeeze_mm": (3.0, 2.0)},
        {"carry_speed_mm_s": (0.0, 1.0)},
        {"long_way_p": 1.5},
        {"turn_modes": ("spin",)},
        {"placers": ((0, 3),)},
        {"midway": (0.3, 1.0)},
    ]
    for bad in bad_configs:
        with pytest.raises(ValueError):
            ShapeInsertExpertConfig(**bad)
