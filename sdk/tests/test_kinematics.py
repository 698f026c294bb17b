"""Hand geometry and delta kinematics, checked against independent computations."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest

from tilde_sdk.errors import TildeError
from tilde_sdk.hand.geometry import HandGeometry
from tilde_sdk.hand.kinematics import FingerKinematics, HandKinematics, UnreachableError
from tilde_sdk.protocol import messages as m

F64 = npt.NDArray[np.float64]
REF = HandGeometry()
# A build unlike the reference in every figure, so nothing passes by symmetry or by luck.
ODD = HandGeometry(
    base_radius_mm=20.0,
    platform_radius_mm=4.0,
    leg_length_mm=40.0,
    stroke_mm=18.0,
    finger_radius_mm=40.0,
    finger_angles_deg=(130.0, 40.0, -50.0, -140.0),
    tower_angles_deg=((-90.0, 30.0, 150.0), (0.0, 100.0, 230.0), (-80.0, 45.0, 160.0), (10.0, 130.0, 250.0)),
    tip_offset_mm=5.0,
)


def cube_grid(stroke: float, n: int) -> F64:
    """(n³, 12) travels: a grid over each finger's actuator cube, a different permutation per finger."""
    g = np.linspace(0.0, stroke, n)
    cube = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    rng = np.random.default_rng(5)
    return np.concatenate([cube[rng.permutation(len(cube))] for _ in range(4)], axis=-1)


def tower_points(geo: HandGeometry, radius: float) -> F64:
    """(4, 3, 3) points at `radius` around each finger centre in each tower's direction, z = 0."""
    out = np.zeros((4, 3, 3))
    for f in range(4):
        fa = math.radians(geo.finger_angles_deg[f])
        for k in range(3):
            ta = math.radians(geo.tower_angles_deg[f][k])
            out[f, k] = [
                geo.finger_radius_mm * math.cos(fa) + radius * math.cos(ta),
                geo.finger_radius_mm * math.sin(fa) + radius * math.sin(ta),
                0.0,
            ]
    return out


def leg_vectors(geo: HandGeometry, joints: F64, tips: F64) -> F64:
    """(..., 4, 3, 3) carriage joint -> platform joint, built from the geometry alone."""
    t = joints.reshape(*joints.shape[:-1], 4, 3)
    carriage = tower_points(geo, geo.base_radius_mm) + np.stack([0 * t, 0 * t, -t], -1)
    platform_centre = tips + np.array([0.0, 0.0, geo.tip_offset_mm])
    platform = platform_centre[..., :, None, :] + tower_points(geo, geo.platform_radius_mm) - tower_points(geo, 0.0)
    return platform - carriage  # type: ignore[no-any-return]


def newton_fk(geo: HandGeometry, joints: F64) -> F64:
    """FK by Gauss-Newton on the leg constraints |platform joint - carriage|² = L², from below the palm."""
    t = joints.reshape(4, 3)
    carriage = tower_points(geo, geo.base_radius_mm)
    carriage[..., 2] = -t
    arm = tower_points(geo, geo.platform_radius_mm) - tower_points(geo, 0.0)
    tips = np.zeros((4, 3))
    for f in range(4):
        p = np.array([*tower_points(geo, 0.0)[f, 0, :2], -geo.leg_length_mm])  # finger centre, deep
        for _ in range(30):
            v = p + arm[f] - carriage[f]  # (3 legs, 3)
            r = np.sum(v * v, axis=-1) - geo.leg_length_mm**2
            p = p - np.linalg.solve(2.0 * v, r)
        tips[f] = p - [0.0, 0.0, geo.tip_offset_mm]
    return tips


# ---- geometry ----------------------------------------------------------------------------------


def test_reference_defaults() -> None:
    assert (REF.base_radius_mm, REF.platform_radius_mm, REF.leg_length_mm) == (15.0, 6.0, 42.0)
    assert REF.finger_radius_mm == 15.0 + REF.base_radius_mm
    assert REF.finger_angles_deg == (135.0, 45.0, -45.0, -135.0)
    assert REF.tower_angles_deg == ((-90.0, 30.0, 150.0),) * 4
    # The wire's target limit and the geometry's stroke are the same 20 mm.
    assert REF.stroke_mm == m.PARAMS[int(m.ParamId.TARGET_MAX_UM)].max / 1000.0 == 20.0


def test_dict_and_file_round_trip(tmp_path: Path) -> None:
    assert HandGeometry.from_dict(ODD.to_dict()) == ODD
    assert json.loads(json.dumps(ODD.to_dict())) == ODD.to_dict()
    for name in ("hand.json", "hand.yaml"):
        ODD.to_file(tmp_path / name)
        assert HandGeometry.from_file(tmp_path / name) == ODD
    (tmp_path / "mine.yml").write_text("leg_length_mm: 40\ntower_angles_deg: [0, 120, 240]\n")
    mine = HandGeometry.from_file(tmp_path / "mine.yml")
    assert mine.leg_length_mm == 40.0 and mine.base_radius_mm == 15.0
    assert mine.tower_angles_deg == ((0.0, 120.0, 240.0),) * 4


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"leg_length_mm": -1.0}, "leg_length_mm must be > 0"),
        ({"stroke_mm": float("nan")}, "stroke_mm must be finite"),
        ({"base_radius_mm": "15"}, "base_radius_mm must be a number"),
        ({"leg_length_mm": 9.0}, "must exceed |base_radius_mm - platform_radius_mm| = 9"),
        ({"platform_radius_mm": 15.0}, "legs are parallel"),
        ({"finger_angles_deg": (0.0, 90.0, 180.0)}, "finger_angles_deg must be 4 numbers"),
        ({"tower_angles_deg": (0.0, 5.0, 120.0)}, "tower_angles_deg[0]: towers 0 and 1 are 5 deg apart"),
        ({"tower_angles_deg": ((0.0, 120.0, 240.0),) * 3}, "tower_angles_deg must be 3 angles"),
    ],
)
def test_invalid_geometry_is_refused_precisely(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError) as exc:
        HandGeometry(**kwargs)  # type: ignore[arg-type]
    assert message in str(exc.value)


def test_bad_files_name_the_problem(tmp_path: Path) -> None:
    p = tmp_path / "hand.json"
    p.write_text('{"leg_lenght_mm": 40}')
    with pytest.raises(ValueError, match=r"hand.json: unknown hand geometry key\(s\) \['leg_lenght_mm'\]"):
        HandGeometry.from_file(p)
    p.write_text("[1, 2]")
    with pytest.raises(ValueError, match="expected a mapping"):
        HandGeometry.from_file(p)
    with pytest.raises(ValueError, match="unknown geometry file type"):
        HandGeometry.from_file(tmp_path / "hand.toml")


# ---- kinematics ----------------------------------------------------------------------------------


@pytest.mark.parametrize("geo", [REF, ODD], ids=["reference", "odd"])
def test_home_is_the_closed_form(geo: HandGeometry) -> None:
    home = HandKinematics(geo).home()
    depth = math.sqrt(geo.leg_length_mm**2 - (geo.base_radius_mm - geo.platform_radius_mm) ** 2)
    for f, a in enumerate(geo.finger_angles_deg):
        c = geo.finger_radius_mm * np.array([math.cos(math.radians(a)), math.sin(math.radians(a))])
        np.testing.assert_allclose(home[f], [*c, -depth - geo.tip_offset_mm], atol=1e-12)
    assert REF.home_depth_mm == pytest.approx(math.sqrt(42**2 - 9**2))


def test_more_travel_moves_the_tip_down_away_from_the_palm() -> None:
    kin = HandKinematics(ODD)
    home = kin.home()
    for s in (1.0, 7.5, ODD.stroke_mm):
        np.testing.assert_allclose(kin.fk(np.full(12, s)), home - [0.0, 0.0, s], atol=1e-12)
    for j in range(12):
        f, a = j // 3, math.radians(ODD.tower_angles_deg[j // 3][j % 3])
        tips = kin.fk(np.eye(12)[j] * 0.5)
        step = tips[f] - home[f]
        assert step[2] < 0.0  # down at first, and pushed away from the tower that moved
        assert step[0] * math.cos(a) + step[1] * math.sin(a) < -0.5
        np.testing.assert_array_equal(np.delete(tips, f, 0), np.delete(home, f, 0))


@pytest.mark.parametrize("geo", [REF, ODD], ids=["reference", "odd"])
def test_fk_ik_round_trips_over_the_actuator_cube(geo: HandGeometry) -> None:
    kin = HandKinematics(geo)
    joints = cube_grid(geo.stroke_mm, 11)  # includes every stroke end and corner
    tips = kin.fk(joints)
    assert tips.shape == (len(joints), 4, 3)
    back = kin.ik(tips)
    assert back.shape == joints.shape and back.min() >= 0.0 and back.max() <= geo.stroke_mm
    np.testing.assert_allclose(back, joints, atol=1e-9)
    np.testing.assert_allclose(kin.fk(back), tips, atol=1e-9)
    assert kin.workspace_check(tips) == []


@pytest.mark.parametrize("geo", [REF, ODD], ids=["reference", "odd"])
def test_every_leg_is_exactly_its_length(geo: HandGeometry) -> None:
    joints = cube_grid(geo.stroke_mm, 7)
    tips = HandKinematics(geo).fk(joints)
    legs = leg_vectors(geo, joints, tips)
    np.testing.assert_allclose(np.linalg.norm(legs, axis=-1), geo.leg_length_mm, rtol=0, atol=1e-9)
    assert np.all(legs[..., 2] < 0.0)  # each platform joint hangs below its carriage


@pytest.mark.parametrize("geo", [REF, ODD], ids=["reference", "odd"])
def test_fk_matches_a_generic_newton_solver(geo: HandGeometry) -> None:
    kin = HandKinematics(geo)
    rng = np.random.default_rng(11)
    for joints in [np.zeros(12), np.full(12, geo.stroke_mm), *rng.uniform(0.0, geo.stroke_mm, (20, 12))]:
        np.testing.assert_allclose(kin.fk(joints), newton_fk(geo, joints), atol=1e-9)


def test_shapes_and_batches() -> None:
    kin = HandKinematics()
    j = np.random.default_rng(2).uniform(0, 20, (2, 5, 12))
    tips = kin.fk(j)
    assert tips.shape == (2, 5, 4, 3)
    np.testing.assert_allclose(kin.fk(j.reshape(2, 5, 4, 3)), tips)
    np.testing.assert_allclose(kin.ik(tips), j, atol=1e-9)
    assert kin.fk(j[0, 0]).shape == (4, 3) and kin.ik(tips[0, 0]).shape == (12,)
    with pytest.raises(ValueError, match=r"expected shape \(\.\.\., 12\) or \(\.\.\., 4, 3\)"):
        kin.fk(np.zeros(11))
    with pytest.raises(ValueError, match=r"fingertips: expected shape"):
        kin.ik(np.zeros(12))
    # One finger on its own agrees with the hand.
    f2 = FingerKinematics(REF, 2)
    np.testing.assert_allclose(f2.fk(j[..., 6:9]) + f2.centre, tips[..., 2, :])
    np.testing.assert_allclose(f2.ik(tips[..., 2, :] - f2.centre), j[..., 6:9], atol=1e-9)


def test_stroke_ends_are_reachable_and_just_past_them_is_not() -> None:
    kin = HandKinematics()
    top, bottom = kin.home(), kin.fk(np.full(12, 20.0))
    np.testing.assert_array_equal(kin.ik(top), np.zeros(12))
    np.testing.assert_allclose(kin.ik(bottom), np.full(12, 20.0), atol=1e-12)

    above = top.copy()
    above[1, 2] += 0.01  # finger 1 alone, 10 µm above its zero-travel height
    with pytest.raises(UnreachableError) as exc:
        kin.ik(above)
    e = exc.value
    assert isinstance(e, TildeError) and e.finger == 1 and e.kind == "stroke" and len(e.problems) == 1
    assert e.problems[0].joints == (3, 4, 5)
    np.testing.assert_allclose(e.problems[0].travel_mm, [-0.01] * 3, atol=1e-9)
    assert e.point_mm == pytest.approx(tuple(above[1]))
    assert "finger 1 cannot reach" in str(e) and "outside the 0..20 mm stroke" in str(e)

    below = bottom.copy()
    below[3, 2] -= 0.01
    (p,) = kin.workspace_check(below)
    assert (p.finger, p.kind, p.joints) == (3, "stroke", (9, 10, 11))
    np.testing.assert_allclose(p.travel_mm, [20.01] * 3, atol=1e-9)
    assert "would need 20.010 mm" in str(p)


def test_leg_that_cannot_reach_is_named() -> None:
    kin = HandKinematics()
    far = kin.home()
    far[2, 0] += 60.0  # finger 2 pulled 60 mm out sideways: no leg spans that
    with pytest.raises(UnreachableError) as exc:
        kin.ik(far)
    (p,) = exc.value.problems
    assert p.finger == 2 and p.kind == "leg" and set(p.joints) <= {6, 7, 8}
    assert all(math.isnan(p.travel_mm[k - 6]) for k in p.joints)
    assert "longer than the 42 mm leg" in str(exc.value)


def test_batched_problems_carry_their_sample() -> None:
    kin = HandKinematics()
    tips = np.stack([kin.home(), kin.home(), kin.home()])
    tips[2, 0, 2] += 1.0
    tips[2, 3, 2] += 1.0
    problems = kin.workspace_check(tips)
    assert [(p.sample, p.finger) for p in problems] == [((2,), 0), ((2,), 3)]
    with pytest.raises(UnreachableError, match=r"sample \[2\]: finger 0 .* \(and 1 more\)"):
        kin.ik(tips)


def test_workspace_matches_the_papers_figure() -> None:
    lo, hi = HandKinematics().workspace_box(21)
    size = hi - lo
    print(f"workspace {size[0]:.1f} x {size[1]:.1f} x {size[2]:.1f} mm, from {lo.round(1)} to {hi.round(1)}")
    # Paper: 110 x 110 x 30 mm for the whole hand.
    assert abs(size[0] - 110.0) < 6.0 and abs(size[1] - 110.0) < 6.0 and abs(size[2] - 30.0) < 2.0
    assert hi[2] < 0.0  # fingertips never rise to the palm
