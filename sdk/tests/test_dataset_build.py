"""The synchronised build: recorded episodes -> zarr replay buffer.

Synthetic episodes (written in the recorder's own format) carry streams at 250, 100,
50 and 30 Hz with jitter; each sample encodes its own index, so the expected pick
at every tick is computed here independently (a plain loop over the samples) and
compared with what the build chose. One test builds from a real recording of the
virtual DeltaHand. `write_episode` is shared with test_lerobot_export.py and
integrations/lerobot/tests/make_tilde_dataset.py.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest
import zarr
from test_recorder import FakeCamera, read_stripes, stripes

from tilde_sdk.dataset import BuildConfig, ReplayBuffer, build_replay_buffer, hold_indices, tick_times
from tilde_sdk.link.device import Device
from tilde_sdk.recorder import ACTIONS, JOINT_STATE, SLIDERS, RecordingSession, SessionConfig, load_episode
from tilde_sdk.recorder.episode_format import DATASET_FILE, FRAME_HEADER, META_FILE, camera_stream, episode_name
from tilde_sdk.recorder.records import RecordFile, write_json_atomic
from tilde_sdk.recorder.writer import encode_jpeg
from tilde_sdk.sim import VirtualDeltaHand

T0 = 1000.0  # host monotonic s where the synthetic episodes start
RATE = 20.0


def jittered(rng: np.random.Generator, hz: float, start: float, duration: float) -> npt.NDArray[np.float64]:
    n = int(duration * hz)
    return start + np.arange(n) / hz + rng.uniform(-0.2, 0.2, n) / hz


def write_episode(
    root: Path,
    index: int,
    *,
    seed: int = 0,
    duration: float = 3.0,
    complete: bool = True,
    task: str = "stack",
    sliders: bool = True,
    actions: bool = True,
    cameras: Sequence[str] = ("wrist",),
    on_ticks: Sequence[int] = (7, 11),
) -> dict[str, npt.NDArray[np.float64]]:
    """An episode folder whose samples carry their index; returns each stream's times."""
    rng = np.random.default_rng(seed)
    folder = root / episode_name(index)
    folder.mkdir(parents=True)
    times: dict[str, npt.NDArray[np.float64]] = {
        "joint_state": jittered(rng, 250, T0 + 0.013, duration),
        "sliders": jittered(rng, 100, T0 + 0.05, duration),
        "actions": jittered(rng, 50, T0 + 0.02, duration),
    }
    for cam in cameras:
        times[camera_stream(cam)] = jittered(rng, 30, T0 + 0.1, duration)
    if not sliders:
        del times["sliders"]
    if not actions:
        del times["actions"]
    first = max(t[0] for t in times.values())
    for name, k in zip(("joint_state", "sliders"), on_ticks, strict=False):  # samples exactly on a tick
        if name in times:
            t = times[name]
            t[np.argmin(abs(t - (first + k / RATE)))] = first + k / RATE
    js = RecordFile(folder / JOINT_STATE.file)
    for i, t in enumerate(times["joint_state"]):
        js.append(JOINT_STATE.struct.pack(t, i * 4000, t, i, i, *[1000] * 11, -i, *[2000] * 11, *[i % 1000] * 12, 1, 0))
    js.close()
    if sliders:
        sl = RecordFile(folder / SLIDERS.file)
        for i, t in enumerate(times["sliders"]):
            sl.append(SLIDERS.struct.pack(t, i * 10000, t, i, *[i % 4096] * 12, i, *[3000] * 11, 0))
        sl.close()
    if actions:
        ac = RecordFile(folder / ACTIONS.file)
        for i, t in enumerate(times["actions"]):
            ac.append(ACTIONS.struct.pack(t, i + 0.25, *[5000.0] * 11))
        ac.close()
    for cam in cameras:
        rf = RecordFile(folder / (camera_stream(cam) + ".rec"))
        for i, t in enumerate(times[camera_stream(cam)]):
            rf.append(FRAME_HEADER.pack(i, t, t + 0.001, 48, 64) + encode_jpeg(stripes(i), 90))
        rf.close()
    meta = {"episode_index": index, "task": task, "complete": complete, "end_reason": "time limit", "boards": {}}
    write_json_atomic(folder / META_FILE, meta, fsync=False)
    if not (root / DATASET_FILE).exists():
        write_json_atomic(root / DATASET_FILE, {"task": task}, fsync=False)
    return times


def latest_at_or_before(times: npt.NDArray[np.float64], tick: float) -> int:
    """The reference pick, the slow obvious way."""
    best = -1
    for i, t in enumerate(times):
        if t <= tick and (best < 0 or t >= times[best]):
            best = i
    assert best >= 0
    return best


def expected_ticks(times: dict[str, npt.NDArray[np.float64]]) -> npt.NDArray[np.float64]:
    t0 = max(t.min() for t in times.values())
    t_end = min(t.max() for t in times.values())
    ticks = []
    k = 0
    while t0 + k / RATE <= t_end:
        ticks.append(t0 + k / RATE)
        k += 1
    return np.array(ticks)


def test_tick_rule_edges() -> None:
    assert list(tick_times([0.0, 0.5], [2.0, 1.5], 2.0)) == [0.5, 1.0, 1.5]  # both ends included
    assert len(tick_times([0.0, 2.0], [1.0, 3.0], 10.0)) == 0  # never overlapping
    assert list(hold_indices([0.3, 0.1, 0.2], [0.1, 0.25, 0.3, 9.0])) == [1, 2, 0, 0]  # unsorted input
    assert list(hold_indices([0.1, 0.2, 0.2], [0.2])) == [2]  # a tie: the one recorded last
    with pytest.raises(ValueError, match="before the stream's first sample"):
        hold_indices([0.5], [0.4])


def test_every_tick_takes_the_latest_sample_at_or_before_it(tmp_path: Path) -> None:
    root = tmp_path / "rec"
    streams = [write_episode(root, i, seed=i, duration=3.0 - i) for i in range(2)]
    report = build_replay_buffer(root, tmp_path / "b.zarr", BuildConfig(rate_hz=RATE))
    rb = ReplayBuffer(tmp_path / "b.zarr")
    assert rb.n_episodes == 2 and report.steps == rb.n_steps and report.skipped == []
    for e, times in enumerate(streams):
        ep = rb.get_episode(e)
        ticks = expected_ticks(times)
        assert len(ticks) == len(ep["timestamp"]) > 30
        np.testing.assert_allclose(ep["timestamp"], ticks, rtol=0, atol=1e-9)
        want = {name: [latest_at_or_before(t, tick) for tick in ticks] for name, t in times.items()}
        np.testing.assert_array_equal(np.round(ep["state"][:, 0] * 1000), want["joint_state"])
        np.testing.assert_array_equal(np.round(ep["target"][:, 0] * 1000), [-i for i in want["joint_state"]])
        np.testing.assert_array_equal(ep["effort"][:, 3], [i % 1000 for i in want["joint_state"]])
        np.testing.assert_array_equal(np.round(ep["sliders"][:, 0] * 1000), want["sliders"])
        np.testing.assert_array_equal(ep["sliders_raw"][:, 5], [i % 4096 for i in want["sliders"]])
        np.testing.assert_allclose(ep["action"][:, 0], (np.array(want["actions"]) + 0.25) / 1000, rtol=1e-6)
        assert [read_stripes(img) for img in ep["img_wrist"]] == [i % 256 for i in want["cam_wrist"]]
        assert ep["state"].dtype == np.float32 and ep["img_wrist"].dtype == np.uint8
        assert rb.episode_meta(e)["action_source"] == "actions" and rb.episode_meta(e)["length"] == len(ticks)


def test_the_layout_is_diffusion_policys_zarr_2_replay_buffer(tmp_path: Path) -> None:
    write_episode(tmp_path / "rec", 0)
    write_episode(tmp_path / "rec", 1, seed=3, duration=2.0)
    build_replay_buffer(tmp_path / "rec", tmp_path / "b.zarr")
    out = tmp_path / "b.zarr"
    for group in ("", "data", "meta"):
        assert json.loads((out / group / ".zgroup").read_text())["zarr_format"] == 2
    ends = json.loads((out / "meta" / "episode_ends" / ".zarray").read_text())
    assert ends["dtype"] == "<i8" and ends["zarr_format"] == 2
    root = zarr.open_group(str(out), mode="r")
    assert set(root["data"].keys()) >= {"state", "action", "target", "sliders", "img_wrist", "timestamp"}  # type: ignore[union-attr]
    rb = ReplayBuffer(out)
    lengths = [len(rb.get_episode(i)["state"]) for i in range(2)]
    assert list(rb.episode_ends) == [lengths[0], sum(lengths)] and rb.episode_of(lengths[0]) == 1
    assert rb.episode_slice(-1) == slice(lengths[0], sum(lengths)) and rb.cameras == ["wrist"]
    assert rb.attrs["rate_hz"] == 20.0 and "sample-and-hold" in rb.attrs["sync_rule"]
    with pytest.raises(FileExistsError):
        build_replay_buffer(tmp_path / "rec", out)


def test_incomplete_episodes_are_skipped_unless_asked_for(tmp_path: Path) -> None:
    root = tmp_path / "rec"
    write_episode(root, 0)
    write_episode(root, 1, complete=False, task="stack")
    default = build_replay_buffer(root, tmp_path / "a.zarr")
    assert [e["episode_index"] for e in default.episodes] == [0]
    assert default.skipped == [{"source": str(root / "episode_000001"), "reason": "incomplete"}]
    included = build_replay_buffer(root, tmp_path / "b.zarr", BuildConfig(include_incomplete=True))
    rb = ReplayBuffer(tmp_path / "b.zarr")
    assert [e["complete"] for e in included.episodes] == [True, False] and rb.n_episodes == 2
    assert rb.episode_meta(1)["complete"] is False and rb.attrs["skipped"] == []


def test_actions_fall_back_to_the_telehand_then_to_the_target(tmp_path: Path) -> None:
    write_episode(tmp_path / "a", 0, actions=False)
    build_replay_buffer(tmp_path / "a", tmp_path / "a.zarr")
    ep = ReplayBuffer(tmp_path / "a.zarr").get_episode(0)
    np.testing.assert_array_equal(ep["action"], ep["sliders"])
    write_episode(tmp_path / "b", 0, actions=False, sliders=False)
    build_replay_buffer(tmp_path / "b", tmp_path / "b.zarr")
    rb = ReplayBuffer(tmp_path / "b.zarr")
    np.testing.assert_array_equal(rb["action"][:], rb["target"][:])
    assert "sliders" not in rb and rb.episode_meta(0)["action_source"] == "target"


def test_images_are_resized_on_request(tmp_path: Path) -> None:
    write_episode(tmp_path / "rec", 0, duration=1.0)
    build_replay_buffer(tmp_path / "rec", tmp_path / "b.zarr", BuildConfig(image_size=(24, 32)))
    rb = ReplayBuffer(tmp_path / "b.zarr")
    images = np.asarray(rb["img_wrist"][:], dtype=np.uint8)
    assert images.shape[1:] == (24, 32, 3)
    frames = rb.get_episode(0)["state"][:, 0]  # any stream will do: the stripes must still read
    assert len({read_stripes(img) for img in images}) > len(frames) // 3


def test_a_real_recording_builds_with_the_picks_it_should(tmp_path: Path) -> None:
    root = tmp_path / "rec"
    cam = FakeCamera("wrist", 30.0)
    try:
        with VirtualDeltaHand(mode="realtime") as hand, Device(hand.host, timeout=1.0) as dev:
            config = SessionConfig(root, "real", num_episodes=1, episode_time_s=1.5, reset_time_s=0)
            RecordingSession(config, deltahand=dev, cameras=[cam]).run()
    finally:
        cam.close()
    build_replay_buffer(root, tmp_path / "b.zarr", BuildConfig(rate_hz=10.0))
    rb = ReplayBuffer(tmp_path / "b.zarr")
    with load_episode(root / "episode_000000") as ep:
        js, frames = ep.stream(JOINT_STATE), ep.cameras["wrist"]
        out: dict[str, Any] = rb.get_episode(0)
        ticks = out["timestamp"]
        assert ticks[0] == max(js["host_time"][0], frames.capture_time[0]) and len(ticks) >= 8
        picks = np.searchsorted(js["host_time"], ticks, side="right") - 1
        np.testing.assert_array_equal(out["state"], js["position_um"][picks] / np.float32(1000))
        np.testing.assert_array_equal(out["action"], out["target"])  # no TeleHand, no host actions
        frame_picks = np.searchsorted(frames.capture_time, ticks, side="right") - 1
        assert [read_stripes(i) for i in out["img_wrist"]] == [int(frames.index[p]) % 256 for p in frame_picks]
