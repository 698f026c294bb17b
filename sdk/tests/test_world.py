"""The MuJoCo world (tilde_sdk.world): model, coupling, camera, tasks, and the virtual DeltaHand
driving it through the SDK."""

from __future__ import annotations

import math
import os
import time
from collections.abc import Iterator

import numpy as np
import numpy.typing as npt
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco's first import, which picks the GL backend
mujoco = pytest.importorskip("mujoco")

from tilde_sdk.clients.deltahand import DeltaHand  # noqa: E402
from tilde_sdk.hand.kinematics import HandKinematics  # noqa: E402
from tilde_sdk.protocol import messages as m  # noqa: E402
from tilde_sdk.sim import VirtualDeltaHand, find_deltahand_binary  # noqa: E402
from tilde_sdk.world import (  # noqa: E402
    BlockSlide,
    CapTwist,
    InHandCamera,
    Intrinsics,
    Task,
    World,
    WorldConfig,
    hand_camera,
)
from tilde_sdk.world.mjcf import MM  # noqa: E402
from tilde_sdk.world.tasks.block_slide import BlockSlideExpertConfig  # noqa: E402

F64 = npt.NDArray[np.float64]
KIN = HandKinematics()
TRACK_TOL_MM = 0.1  # free-space settled tracking error
FORCE_SLACK = 1.02  # the contact solver's rounding around the coupling's limit


def push_tips(x: float, y: float = 10.0, z: float = -52.0) -> F64:
    """Fingers 0 and 3 (both at hand -x) side by side at (x, +-y, z); the others at home."""
    tips = KIN.home()
    tips[0] = (x, y, z)
    tips[3] = (x, -y, z)
    return tips


@pytest.fixture
def free_world() -> World:
    return World()


# ---- the model ----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "task",
    [None, *(BlockSlide(o) for o in BlockSlide.objects("train") + BlockSlide.objects("test"))]
    + [CapTwist(o) for o in CapTwist.objects("train") + CapTwist.objects("test")],
    ids=lambda t: "empty" if t is None else f"{t.name}-{t.obj.name}",
)
def test_model_compiles_with_every_object(task: Task | None) -> None:
    w = World(task)
    assert w.model.nu == 12  # one servo per fingertip axis
    # The tips start at rest on FK of zero travel, touching nothing but (maybe) the table.
    np.testing.assert_allclose(w.fingertips_mm(), KIN.home(), atol=1e-9)
    assert w.tip_object_contacts() == []
    w.step(0.05)
    assert np.all(np.isfinite(w.data.qpos))


def test_held_out_objects_differ_from_training_ones() -> None:
    for cls in (BlockSlide, CapTwist):
        train = {(o.shape, o.size_mm) for o in cls.objects("train")}
        test = {(o.shape, o.size_mm) for o in cls.objects("test")}
        assert test and not train & test
        assert {o.shape for o in cls.objects("test")} - {o.shape for o in cls.objects("train")}  # other shapes


def test_geometry_comes_from_hand_geometry() -> None:
    from tilde_sdk.hand.geometry import HandGeometry

    kin = HandKinematics(HandGeometry(finger_radius_mm=34.0, leg_length_mm=45.0))
    w = World(kinematics=kin)
    np.testing.assert_allclose(w.fingertips_mm(), kin.home(), atol=1e-9)
    assert w.palm_height_mm == pytest.approx(kin.geometry.home_depth_mm + 20.0 + 7.0 - 4.0)


# ---- the coupling ---------------------------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fingertips_track_commanded_joints_in_free_space(free_world: World, seed: int) -> None:
    joints = np.random.default_rng(seed).uniform(0.0, 20.0, 12)
    free_world.set_joints(joints)
    free_world.step(0.2)
    np.testing.assert_allclose(free_world.targets_mm(), KIN.fk(joints), atol=1e-9)
    err = free_world.tracking_error_mm()
    assert err.max() < TRACK_TOL_MM, err
    assert np.abs(free_world.coupling.velocities_mm_s()).max() < 1.0  # settled, not passing through


def test_coupling_is_a_damped_spring_that_settles_fast(free_world: World) -> None:
    """A 10 mm step: no overshoot beyond 0.5 mm (critically damped) and within 0.1 mm in 80 ms
    (40 ms of target slew at 250 mm/s, then the spring settles)."""
    w = free_world
    start = w.fingertips_mm()[0, 2]
    w.set_joints(np.r_[np.full(3, 10.0), np.zeros(9)])
    target = w.targets_mm()[0, 2]
    assert target == pytest.approx(start - 10.0)
    zs = []
    for _ in range(80):
        w.step(0.001)
        zs.append(w.fingertips_mm()[0, 2])
    assert min(zs) > target - 0.5
    assert abs(zs[-1] - target) < 0.1


@pytest.mark.parametrize("how", ["joints into a raised table", "target far below the table"])
def test_coupling_force_is_bounded_against_the_table(how: str) -> None:
    if how == "joints into a raised table":
        # Table 45 mm under the palm: full stroke would sink the tips 23 mm into it (9 N of spring).
        w = World(config=WorldConfig(palm_height_mm=45.0))
        w.set_joints(np.full(12, 20.0))
    else:
        w = World()
        w.set_fingertip_targets(KIN.home() - (0.0, 0.0, 60.0))  # 40 mm below the table top
    limit = w.config.coupling.force_limit_n
    peak = np.zeros(4)
    for _ in range(50):
        w.step(0.01)
        peak = np.maximum(peak, w.coupling.contact_normal_n())
    normal = w.coupling.contact_normal_n()
    assert np.all(peak <= limit * FORCE_SLACK), (peak, limit)
    # The spring is saturated (a stiffer or unlimited coupling would press harder), and holds the tip.
    np.testing.assert_allclose(normal, limit, rtol=0.02)
    np.testing.assert_allclose(w.coupling.contact_forces_n()[:, 2], limit, rtol=0.02)  # upward on the tips
    np.testing.assert_allclose(w.coupling.servo_forces_n()[:, 2], -limit, rtol=1e-6)
    tip_bottom = w.fingertips_mm()[:, 2] + w.palm_height_mm - w.config.tip.radius_mm
    assert np.all(tip_bottom > -1.0), tip_bottom  # the rubber skin gives ~0.6 mm; the tip stays on top


# ---- Block Slide -----------------------------------------------------------------------------------
def test_block_moves_when_pushed_by_fingertips() -> None:
    task = BlockSlide()
    w = World(task)
    task.place_block((0.0, 0.0), 0.0)  # faces square to the hand axes
    w.set_joints(KIN.ik(push_tips(-28.0)))  # beside the block's -x face, below its top
    w.step(0.3)
    before = task.block_pose()[0]
    assert np.hypot(*before[:2]) < 0.2  # not touched yet
    for x in np.linspace(-28.0, -8.0, 60):  # 20 mm in 1.2 s
        w.set_joints(KIN.ik(push_tips(x)))
        w.step(0.02)
    w.step(0.3)
    after, yaw, tilt = task.block_pose()
    # The face ends at the tips' surface: x_tip + tip radius + half the block.
    expect = -8.0 + w.config.tip.radius_mm + 15.0
    assert after[0] == pytest.approx(expect, abs=1.0)
    assert abs(after[1]) < 1.0 and abs(yaw) < math.radians(3.0) and tilt < math.radians(3.0)
    assert np.all(w.coupling.contact_normal_n() <= w.config.coupling.force_limit_n * FORCE_SLACK)


def test_block_slide_success_flips_at_the_goal() -> None:
    task = BlockSlide()
    w = World(task, seed=3)
    assert not task.success()
    assert task.info()["distance_mm"] >= 10.0
    task.place_block(task.goal_mm, 0.3)
    mujoco.mj_forward(w.model, w.data)
    assert task.success()
    task.place_block(task.goal_mm + np.array([1.2 * task.tolerance_mm, 0.0]))
    assert not task.success()
    task.place_block(task.goal_mm + np.array([0.8 * task.tolerance_mm, 0.0]))
    assert task.success()
    # Tipped over at the goal is no success.
    q = task.data.qpos[task._qpos + 3 : task._qpos + 7]
    q[:] = (math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0)
    assert not task.success()


def test_block_slide_fixed_goal_layout() -> None:
    task = BlockSlide()
    w = World(task)
    rng = np.random.default_rng(7)
    starts = []
    for _ in range(50):
        w.reset(rng, joints_mm=BlockSlideExpertConfig().rest_joints())
        assert np.array_equal(task.goal_mm, np.asarray(task.goal_xy_mm))
        assert task.start_x_mm[0] <= task.start_mm[0] <= task.start_x_mm[1]
        assert task.start_y_mm[0] <= task.start_mm[1] <= task.start_y_mm[1]
        assert task.info()["distance_mm"] > task.tolerance_mm  # never solved at reset
        assert w.tip_object_contacts() == []
        starts.append(task.start_mm.copy())
    assert np.ptp(np.array(starts), axis=0).min() > 3.0  # the start is really random


def test_block_slide_goals_stay_in_reach() -> None:
    task = BlockSlide(goal_xy_mm=None)
    w = World(task)
    rng = np.random.default_rng(7)
    for _ in range(50):
        w.reset(rng)
        assert np.hypot(*task.goal_mm) <= task.goal_max_radius_mm + 1e-9
        assert np.hypot(*task.start_mm) <= task.start_radius_mm + 1e-9
        d = float(np.hypot(*(task.goal_mm - task.start_mm)))
        assert task.goal_distance_mm[0] <= d <= task.goal_distance_mm[1]
        assert w.tip_object_contacts() == []


def state(w: World) -> F64:
    mocap = np.asarray(w.data.mocap_pos, dtype=np.float64).ravel()
    out: F64 = np.concatenate([np.asarray(w.data.qpos, dtype=np.float64), mocap, w.model.body_pos.ravel()])
    return out


@pytest.mark.parametrize("cls", [BlockSlide, CapTwist])
def test_resets_repeat_with_a_seed_and_differ_across_seeds(cls: type[Task]) -> None:
    w = World(cls())
    w.reset(np.random.default_rng(11))
    a = state(w)
    w.step(0.1)
    w.reset(np.random.default_rng(11))
    np.testing.assert_array_equal(state(w), a)
    assert w.time == 0.0
    w.reset(np.random.default_rng(12))
    assert not np.allclose(state(w), a)


# ---- Cap Twist -------------------------------------------------------------------------------------
def test_cap_twist_success_flips_at_the_target() -> None:
    task = CapTwist(direction=0)
    w = World(task, seed=4)
    assert not task.success()
    assert 30.0 <= abs(task.info()["target_deg"]) <= 60.0
    task.set_angle(task.target_rad + math.radians(0.8 * task.tolerance_deg))
    assert task.success()
    task.set_angle(task.target_rad - math.radians(1.2 * task.tolerance_deg))
    assert not task.success()
    task.set_angle(-task.target_rad)  # the wrong way
    assert not task.success()
    del w


def _bearing_deg(task: CapTwist, w: World, geom: str) -> float:
    """The direction (deg) of a geom's centre from the cap's centre, seen from above."""
    mujoco.mj_forward(w.model, w.data)
    d = w.data.geom_xpos[mujoco.mj_name2id(w.model, mujoco.mjtObj.mjOBJ_GEOM, geom)][:2] / MM - task.centre_mm
    return math.degrees(math.atan2(d[1], d[0]))


@pytest.mark.parametrize("seed", range(4))
def test_the_target_tick_shows_where_the_stripe_must_point(seed: int) -> None:
    """The goal is in the scene: the tick's direction from the cap's centre is the target angle, so
    turned by the target, the stripe points at it (and before, it does not)."""
    task = CapTwist(direction=0)
    w = World(task, seed=seed)

    def gap_deg() -> float:
        a = math.radians(_bearing_deg(task, w, "cap_marker") - _bearing_deg(task, w, "cap_target"))
        return abs(math.degrees(math.atan2(math.sin(a), math.cos(a))))

    tick = w.data.geom_xpos[mujoco.mj_name2id(w.model, mujoco.mjtObj.mjOBJ_GEOM, "cap_target")][:2] / MM
    assert np.hypot(*(tick - task.centre_mm)) > task.obj.radius_mm  # outside the wall, on the table
    assert gap_deg() == pytest.approx(abs(math.degrees(task.target_rad)), abs=0.5)
    task.set_angle(task.target_rad)
    assert gap_deg() < 0.5 and task.success()


def test_cap_turns_when_two_fingertips_rub_its_top() -> None:
    task = CapTwist(offset_mm=0.0)
    w = World(task)

    def pose(s: float, z: float) -> F64:
        tips = KIN.home()
        for f, deg in ((0, 135.0), (2, -45.0)):  # opposite fingers, 9 mm from the axis
            a = math.radians(deg)
            radial, tangent = np.array([math.cos(a), math.sin(a)]), np.array([-math.sin(a), math.cos(a)])
            tips[f] = (*(9.0 * radial + s * tangent), z)
        return tips

    top = -w.palm_height_mm + task.obj.height_mm + 0.5  # the cap's top, hand frame
    press = top + w.config.tip.radius_mm - 3.0  # tips 3 mm into it
    w.set_joints(KIN.ik(pose(-4.0, press)))
    w.step(0.3)
    assert w.coupling.contact_normal_n()[[0, 2]].min() > 0.2
    for s in np.linspace(-4.0, 4.0, 40):  # 8 mm of arc at 9 mm radius: 51 deg without slip
        w.set_joints(KIN.ik(pose(s, press)))
        w.step(0.02)
    turned = task.info()["turned_deg"]
    assert 15.0 < turned < 55.0, turned  # counter-clockwise seen from above, with some slip


# ---- the camera --------------------------------------------------------------------------------------
def test_intrinsics_from_fovy() -> None:
    k = Intrinsics.from_fovy(60.0, (240, 320))
    assert k.fy == pytest.approx(120.0 / math.tan(math.radians(30.0)))
    assert (k.fx, k.cx, k.cy, k.width, k.height) == (k.fy, 160.0, 120.0, 320, 240)
    np.testing.assert_allclose(k.project_hand([0.0, 0.0, -50.0]), (160.0, 120.0))
    u, v = k.project_hand([10.0, 5.0, -50.0])
    assert u > 160.0 and v < 120.0  # +x right, +y up: a top view


def test_camera_renders_and_sees_a_fingertip_move(free_world: World) -> None:
    cam = InHandCamera(free_world)
    try:
        a = cam.render()
        assert a.shape == (240, 320, 3) and a.dtype == np.uint8
        assert a.std() > 5.0  # not a blank frame
        free_world.set_joints(np.r_[np.full(3, 15.0), np.zeros(9)])  # finger 0 moves 15 mm down
        free_world.step(0.2)
        b = cam.render()
        changed = np.any(a != b, axis=-1)
        assert changed.mean() > 0.01
        # Only finger 0's quadrant (hand -x, +y: image left, top) changes.
        assert changed[:120, :160].sum() > 0.9 * changed.sum()
        assert cam.render().tobytes() == b.tobytes()  # a still world renders the same frame
    finally:
        cam.close()


def test_camera_intrinsics_match_the_rendered_image(free_world: World) -> None:
    """The red tip's image centroid sits where the documented intrinsics project its centre."""
    w = free_world
    target = KIN.home()
    target[0] = (-9.0, 9.0, -50.0)
    w.set_joints(KIN.ik(target))
    w.step(0.3)
    cam = InHandCamera(w, draw_legs=False)
    try:
        img = cam.render().astype(np.int32)
    finally:
        cam.close()
    red = (img[..., 0] > 150) & (img[..., 1] < 110) & (img[..., 2] < 110)
    vs, us = np.nonzero(red)
    assert len(us) > 200
    u, v = cam.intrinsics.project_hand(w.fingertips_mm()[0])
    # Pixel (i, j) has its centre at (j + 0.5, i + 0.5); a sphere's image centre shifts a little outward.
    assert us.mean() + 0.5 == pytest.approx(u, abs=2.0)
    assert vs.mean() + 0.5 == pytest.approx(v, abs=2.0)
    # Its apparent radius too: r_px ~ f * r / depth.
    radius_px = math.sqrt(len(us) / math.pi)
    assert radius_px == pytest.approx(cam.intrinsics.fx * 7.0 / 50.0, rel=0.1)


def test_hand_camera_is_an_sdk_camera_rendering_on_its_own_thread(free_world: World) -> None:
    with hand_camera(free_world, fps=30.0) as cam:
        frame = cam.wait_first(5.0)
        assert frame.image.shape == (240, 320, 3)
        t0 = time.monotonic()
        while cam.stats().frames < 5 and time.monotonic() - t0 < 5.0:
            time.sleep(0.02)
        assert cam.stats().frames >= 5


# ---- the virtual DeltaHand through the SDK ----------------------------------------------------------
@pytest.fixture
def virtual_hand() -> Iterator[DeltaHand]:
    try:
        binary = find_deltahand_binary()
    except FileNotFoundError as exc:
        pytest.fail(str(exc), pytrace=False)
    with VirtualDeltaHand(binary=binary, mode="realtime") as sim, DeltaHand(sim.host) as hand:
        yield hand


def test_world_follows_the_virtual_deltahand(virtual_hand: DeltaHand) -> None:
    """set_targets -> the firmware's controller moves the actuator plants -> JOINT_STATE -> FK ->
    the MuJoCo fingertips follow."""
    hand = virtual_hand
    w = World()
    hand.position_mode()
    w.follow_for(hand, 0.2)
    pose = np.array([4.0, 12.0, 8.0, 15.0, 5.0, 10.0, 16.0, 3.0, 9.0, 2.0, 6.0, 18.0])  # the plants start at 10
    hand.set_targets(pose)
    first = w.fingertips_mm().copy()
    w.follow_for(hand, 2.0)
    st = hand.latest(m.JointState)
    assert st is not None
    measured = np.asarray(st.position_um, dtype=np.float64) / 1000.0
    assert np.abs(measured - pose).max() < 0.6  # the firmware reached its targets (0.5 mm deadband)
    # The world tracks the measured joints (not the targets): FK of the last joint state it used.
    np.testing.assert_allclose(w.joints_mm, measured, atol=0.05)
    w.step(0.1)
    np.testing.assert_allclose(w.fingertips_mm(), KIN.fk(w.joints_mm), atol=TRACK_TOL_MM)
    assert np.linalg.norm(w.fingertips_mm() - first, axis=-1).min() > 3.0  # every finger moved
