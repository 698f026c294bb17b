"""Episode plots and the mapping error (tilde_sdk.tools.plot), on synthetic data with known answers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest

from tilde_sdk.recorder.episode_format import ACTIONS, JOINT_STATE, SLIDERS
from tilde_sdk.recorder.reader import Episode
from tilde_sdk.tools.plot import EpisodeArrays, from_recording, load_episode, make_episode_plots, mapping_error

F64 = npt.NDArray[np.float64]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
OFFSETS_MM = np.array([0.2 + 0.01 * j for j in range(12)])  # a different, known error per joint
SIGNS = np.array([1.0 if j % 2 else -1.0 for j in range(12)])  # the error is absolute: signs must not cancel


def pose(t: F64) -> F64:
    """A smooth (n, 12) trajectory in mm: each joint its own slow sine around 10 mm."""
    j = np.arange(12)
    return 10.0 + 4.0 * np.sin(2 * np.pi * 0.3 * (1 + 0.1 * j) * t[:, None] + 0.5 * j)


def synthetic(latency_s: float = 0.0) -> EpisodeArrays:
    """Desired at 133 Hz; actual at 250 Hz on another clock phase, offset per joint and lagging."""
    td = np.arange(0.0, 4.0, 1 / 133)
    ta = np.arange(0.0013, 4.0, 1 / 250)
    actual = pose(ta - latency_s) + SIGNS * OFFSETS_MM
    return EpisodeArrays.from_arrays(
        td, pose(td), actual, {"sliders": td, "joint_state": ta}, actual_time=ta, name="synthetic"
    )


def test_mapping_error_recovers_a_known_offset_per_joint() -> None:
    ep = synthetic()
    err = mapping_error(ep.desired_time, ep.desired_mm, ep.actual_time, ep.actual_mm)
    np.testing.assert_allclose(err.per_joint_mm, OFFSETS_MM, atol=2e-3)
    assert err.mean_mm == pytest.approx(float(OFFSETS_MM.mean()), abs=2e-3)
    assert err.latency_s == 0.0


def test_constant_offset_of_0_2_mm_gives_0_2_mm() -> None:
    t = np.linspace(0.0, 2.0, 401)
    err = mapping_error(t, pose(t), t, pose(t) + 0.2)
    assert err.per_joint_mm == pytest.approx((0.2,) * 12, abs=1e-9)
    assert err.samples == t.size


def test_actual_is_sampled_at_the_desired_timestamps() -> None:
    # Desired is a ramp; actual equals it but is sampled at other times: aligned, the error is ~0.
    td = np.linspace(0.0, 1.0, 50)
    ta = np.linspace(0.0, 1.0, 377)

    def ramp(t: F64) -> F64:
        return np.repeat((5.0 + 10.0 * t)[:, None], 12, axis=1)

    err = mapping_error(td, ramp(td), ta, ramp(ta))
    assert max(err.per_joint_mm) < 1e-9
    # Pairing samples by index instead of by time would be wrong by millimetres.
    assert float(np.mean(np.abs(ramp(td) - ramp(ta)[: td.size]))) > 1.0


def test_latency_compensation_removes_a_known_lag() -> None:
    ep = synthetic(latency_s=0.05)
    raw = mapping_error(ep.desired_time, ep.desired_mm, ep.actual_time, ep.actual_mm)
    comp = mapping_error(ep.desired_time, ep.desired_mm, ep.actual_time, ep.actual_mm, latency_s=0.05)
    assert raw.mean_mm > float(OFFSETS_MM.mean()) + 0.1  # the lag adds error
    np.testing.assert_allclose(comp.per_joint_mm, OFFSETS_MM, atol=2e-3)
    assert comp.latency_s == 0.05


def test_desired_outside_the_actual_record_is_left_out() -> None:
    td = np.linspace(0.0, 2.0, 201)
    ta = np.linspace(0.5, 1.5, 101)
    err = mapping_error(td, pose(td), ta, pose(ta) + 0.3)
    inside = int(np.sum((td >= 0.5) & (td <= 1.5)))
    assert err.samples == inside
    assert err.per_joint_mm == pytest.approx((0.3,) * 12, abs=2e-3)


def test_mapping_error_rejects_bad_input() -> None:
    t = np.linspace(0.0, 1.0, 10)
    with pytest.raises(ValueError, match="no desired sample"):
        mapping_error(t, pose(t), t + 5.0, pose(t))
    with pytest.raises(ValueError, match="expected shape"):
        mapping_error(t, pose(t)[:, :11], t, pose(t))
    with pytest.raises(ValueError, match="must not decrease"):
        mapping_error(t[::-1], pose(t), t, pose(t))


def test_make_episode_plots_writes_pngs_and_reports_the_numbers(tmp_path: Path) -> None:
    report = make_episode_plots(synthetic(), tmp_path / "plots")
    assert set(report.figures) == {"joints", "rates", "mapping_error"}
    for path in report.figures.values():
        data = path.read_bytes()
        assert path.parent == tmp_path / "plots" and data[:8] == PNG_MAGIC and len(data) > 10_000
    np.testing.assert_allclose(report.mapping_error_mm, OFFSETS_MM, atol=2e-3)
    assert report.streams["joint_state"].rate_hz == pytest.approx(250.0, rel=1e-3)
    assert report.streams["sliders"].median_gap_ms == pytest.approx(1000 / 133, rel=1e-3)


def test_npz_round_trip(tmp_path: Path) -> None:
    ep = synthetic()
    path = ep.save_npz(tmp_path / "ep.npz")
    back = load_episode(path)
    np.testing.assert_array_equal(back.actual_mm, ep.actual_mm)
    np.testing.assert_array_equal(back.desired_time, ep.desired_time)
    np.testing.assert_array_equal(back.stream_times["sliders"], ep.stream_times["sliders"])
    with pytest.raises(ValueError, match="neither an episode folder"):
        load_episode(tmp_path / "nothing.txt")


def _rows(spec_dtype: np.dtype[np.void], t: F64, **fields: F64) -> npt.NDArray[np.void]:
    rows = np.zeros(t.size, spec_dtype)
    rows["host_time"] = t
    for k, v in fields.items():
        rows[k] = np.round(v)
    return rows


def test_from_recording_uses_sliders_then_actions(tmp_path: Path) -> None:
    ta, td = np.arange(0.0, 2.0, 1 / 250), np.arange(0.0, 2.0, 1 / 133)
    js = _rows(JOINT_STATE.dtype, ta, position_um=(pose(ta) + 0.2) * 1000, target_um=pose(ta) * 1000)
    sl = _rows(SLIDERS.dtype, td, joint_um=pose(td) * 1000)
    ep = Episode(tmp_path, {}, {JOINT_STATE.name: js, SLIDERS.name: sl}, {})
    arrays = from_recording(ep)
    assert "sliders" in arrays.name and set(arrays.stream_times) == {"joint_state", "sliders"}
    err = mapping_error(arrays.desired_time, arrays.desired_mm, arrays.actual_time, arrays.actual_mm)
    assert err.per_joint_mm == pytest.approx((0.2,) * 12, abs=2e-3)  # um -> mm, sliders as desired
    # Host actions, when the episode has them, are what was desired.
    act = np.zeros(td.size, ACTIONS.dtype)
    act["host_time"], act["target_um"] = td, (pose(td) - 0.5) * 1000
    ep.streams[ACTIONS.name] = act
    arrays = from_recording(ep)
    err = mapping_error(arrays.desired_time, arrays.desired_mm, arrays.actual_time, arrays.actual_mm)
    assert "actions" in arrays.name and err.mean_mm == pytest.approx(0.7, abs=2e-3)
    with pytest.raises(ValueError, match="JOINT_STATE"):
        from_recording(Episode(tmp_path, {}, {SLIDERS.name: sl}, {}))
