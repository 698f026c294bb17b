"""The runner on the virtual DeltaHand (the real firmware core): timing, async inference,
clipping, and the safe stops. Policies here are scripted so each property is checked exactly."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import torch
from fixtures import make_replay_buffer

from tilde_policy.config.configuration_data import DataConfig
from tilde_policy.config.configuration_models import BCConfig, DiffusionConfig
from tilde_policy.config.configuration_train import TrainConfig
from tilde_policy.data import Normalizer, make_datasets
from tilde_policy.models import make_policy
from tilde_policy.models.base import Policy
from tilde_policy.runner import (
    ActionChunk,
    LoadedPolicy,
    Observation,
    PolicyRunner,
    RunnerConfig,
    infer_actions,
    load_policy,
    open_log,
    policy_input,
)
from tilde_policy.train import train
from tilde_sdk.clients.deltahand import DeltaHand
from tilde_sdk.protocol import messages as m
from tilde_sdk.sim.deltahand_sim import VirtualDeltaHand

H, TO = 16, 2


class ScriptedPolicy(Policy):
    """predict_action returns `chunk_mm` (normalised by the runner's normaliser), after `delay_s`."""

    def __init__(self, chunk_mm: np.ndarray, normalizer: Normalizer, delay_s: float = 0.0) -> None:
        super().__init__()
        self.config = BCConfig(cameras=(), horizon=H, n_obs_steps=TO, n_action_steps=8, hidden_dims=(8,))
        self.normalizer = normalizer
        self.chunk_mm = torch.as_tensor(chunk_mm, dtype=torch.float32)
        self.delay_s = delay_s
        self.calls: list[torch.Tensor] = []

    def predict_action(self, obs: dict[str, torch.Tensor], generator: torch.Generator | None = None) -> torch.Tensor:
        self.calls.append(obs["state"])
        time.sleep(self.delay_s)
        return self.normalizer.normalize("action", self.chunk_mm).unsqueeze(0)


def identity_normalizer() -> Normalizer:
    lo, hi = np.zeros((1, 12), np.float32), np.full((1, 12), 20.0, np.float32)
    return Normalizer().fit({"state": np.concatenate([lo, hi]), "action": np.concatenate([lo, hi])})


def scripted(chunk_mm: np.ndarray, delay_s: float = 0.0, downsample: int = 3) -> LoadedPolicy:
    norm = identity_normalizer()
    data = DataConfig(path="unused", horizon=H, n_obs_steps=TO, n_action_steps=8, downsample=downsample)
    return LoadedPolicy.from_parts(ScriptedPolicy(chunk_mm, norm, delay_s), norm, data, rate_hz=20.0)


def with_camera(chunk_mm: np.ndarray) -> LoadedPolicy:
    """A scripted policy that also asks for an "in_hand" camera (24x32 frames)."""
    norm = identity_normalizer()
    pol = ScriptedPolicy(chunk_mm, norm)
    pol.config = BCConfig(cameras=("in_hand",), image_size=(24, 32), horizon=H, n_obs_steps=TO, hidden_dims=(8,))
    data = DataConfig(path="x", cameras=("in_hand",), image_size=(24, 32), horizon=H)
    return LoadedPolicy.from_parts(pol, norm, data, rate_hz=20.0, frame_sizes={"in_hand": (24, 32)})


@pytest.fixture(scope="module")
def hand() -> Iterator[DeltaHand]:
    with VirtualDeltaHand(mode="realtime", seed=3) as sim, DeltaHand(sim.host) as dh:
        dh.position_mode()
        yield dh


def settle(hand: DeltaHand, pose_mm: float = 10.0, tol: float = 0.3, timeout: float = 5.0) -> None:
    hand.set_targets([pose_mm] * 12)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if np.max(np.abs(hand.positions_mm() - pose_mm)) < tol:
            return
        hand.set_targets([pose_mm] * 12)
        time.sleep(0.02)
    raise AssertionError(f"hand did not settle at {pose_mm} mm: {hand.positions_mm()}")


# ---------------------------------------------------------------- pieces


def test_chunk_interpolates_and_holds_at_the_ends() -> None:
    acts = np.stack([np.full(12, v) for v in (0.0, 2.0, 6.0)])
    c = ActionChunk(index=4, t0=10.0, step_s=0.5, actions_mm=acts, obs_time=10.0, ready_time=10.05)
    assert c.end_time == pytest.approx(11.0) and c.latency_s == pytest.approx(0.05)
    assert c.at(9.0)[0] == 0.0 and c.at(10.25)[0] == pytest.approx(1.0) and c.at(10.75)[0] == pytest.approx(4.0)
    assert c.at(11.0)[0] == 6.0 and c.at(99.0)[0] == 6.0


def test_runner_input_is_the_datasets_eval_item(tmp_path: Path) -> None:
    """What the runner feeds a policy equals what it was trained on for the same frames:
    the same normalisation, frame resize and centre crop (one code path each)."""
    rb = make_replay_buffer(tmp_path / "rb.zarr", n_episodes=2, lengths=12, image_size=(30, 40), cameras=("in_hand",))
    cfg = DataConfig(path=rb, cameras=("in_hand",), image_size=(24, 32), val_episodes=(1,), horizon=H, downsample=1)
    _, val, norm = make_datasets(cfg)
    item = val[3]  # a window without edge padding: rows are the episode's steps 3, 4 of its obs
    rows = val.sampler[3][:TO]
    from tilde_sdk.dataset import ReplayBuffer

    buf = ReplayBuffer(rb)
    history = [
        Observation(
            float(i),
            np.asarray(buf["state"][r], np.float64),
            0.0,
            {"in_hand": np.asarray(buf["img_in_hand"][r])},
            {"in_hand": 0.0},
        )
        for i, r in enumerate(rows)
    ]
    pol = make_policy(
        DiffusionConfig(cameras=("in_hand",), image_size=(24, 32), encoder_width=8, down_dims=(16, 32), horizon=H)
    )
    lp = LoadedPolicy.from_parts(pol, norm, cfg, rate_hz=20.0, frame_sizes={"in_hand": (30, 40)})
    got = policy_input(history, lp, torch.device("cpu"))
    assert torch.allclose(got["state"][0], item["obs"]["state"], atol=1e-6)
    assert torch.equal(got["img_in_hand"][0], item["obs"]["img_in_hand"])
    # A camera that delivers larger frames is resized to the stored size first.
    big = [
        Observation(
            o.host_time, o.state_mm, 0.0, {"in_hand": np.repeat(np.repeat(o.images["in_hand"], 2, 0), 2, 1)}, {}
        )
        for o in history
    ]
    assert torch.allclose(
        policy_input(big, lp, torch.device("cpu"))["img_in_hand"][0], item["obs"]["img_in_hand"], atol=2 / 255
    )


def test_loaded_checkpoint_infers_like_the_trained_policy(tmp_path: Path) -> None:
    rb = make_replay_buffer(tmp_path / "rb.zarr", n_episodes=3, lengths=20, image_size=(24, 32), cameras=("in_hand",))
    dcfg = DataConfig(path=rb, cameras=("in_hand",), image_size=(20, 28), horizon=H, downsample=2)
    train_ds, val_ds, norm = make_datasets(dcfg)
    pcfg = DiffusionConfig(
        cameras=("in_hand",), image_size=(20, 28), encoder_width=8, down_dims=(16, 32), horizon=H, step_embed_dim=16
    )
    pol = make_policy(pcfg)
    res = train(
        pol,
        train_ds,
        TrainConfig(
            out_dir=str(tmp_path / "run"),
            steps=2,
            batch_size=4,
            warmup_steps=1,
            val_every=100,
            checkpoint_every=2,
            num_workers=0,
            log_every=1,
        ),
        val_ds=val_ds,
        normalizer=norm,
        data_config=dcfg,
        policy_type="dp",
        progress=False,
    )
    lp = load_policy(tmp_path / "run")
    assert lp.rate_hz == 20.0 and lp.frame_sizes == {"in_hand": (24, 32)} and lp.step_s == pytest.approx(0.1)
    assert res.last_checkpoint is not None and lp.source == str(res.last_checkpoint)
    rng = np.random.default_rng(0)
    hist = [
        Observation(
            0.0, rng.uniform(0, 20, 12), 0.0, {"in_hand": rng.integers(0, 255, (24, 32, 3), dtype=np.uint8)}, {}
        )
        for _ in range(2)
    ]
    a = infer_actions(lp, hist, torch.device("cpu"), torch.Generator().manual_seed(1))
    b = infer_actions(lp, hist, torch.device("cpu"), torch.Generator().manual_seed(1))
    assert a.shape == (H - TO + 1, 12) and np.array_equal(a, b) and np.all(np.isfinite(a))


# ---------------------------------------------------------------- closed loop on the virtual hand


def test_runner_drives_the_hand_at_the_control_rate(hand: DeltaHand, tmp_path: Path) -> None:
    settle(hand, 10.0)
    chunk = np.linspace(10.0, 14.0, H)[:, None].repeat(12, 1)  # a ramp: the executed part starts at row TO-1
    lp = scripted(chunk)
    sent: list[tuple[float, np.ndarray]] = []
    runner = PolicyRunner(
        lp,
        hand,
        {},
        RunnerConfig(control_hz=50.0, log_path=str(tmp_path / "run.jsonl")),
        on_send=lambda t, now: sent.append((now, t)),
    )
    res = runner.run(duration_s=2.0)
    st = res.stats
    print(st)
    assert res.stop_reason == "duration" and res.held, res
    assert 40 <= st.send_hz <= 55, st  # 50 Hz, a little under on a loaded host
    assert st.chunks >= 2 and st.stalls == 0 and st.clipped_sends == 0
    first = np.array([t for _, t in sent[:1]])[0]
    assert np.allclose(first, chunk[TO - 1], atol=0.3)  # starts from the chunk's "now" action, not its past
    assert all(np.all(t >= 10.0 - 1e-9) and np.all(t <= 14.0 + 1e-9) for _, t in sent)
    events = open_log(tmp_path / "run.jsonl")
    assert next(e["event"] for e in events) == "chunk" and events[-1]["event"] == "stop"
    assert events[-1]["stats"]["chunks"] == st.chunks
    # Each new chunk was asked for from the newest observation: its state is the hand's, not a stale copy.
    assert isinstance(lp.policy, ScriptedPolicy)
    calls = lp.policy.calls
    assert len(calls) == st.chunks and not torch.equal(calls[0], calls[-1])


def test_slow_inference_never_makes_the_hand_wait(hand: DeltaHand) -> None:
    """A 250 ms inference (longer than a policy step) runs while the previous chunk executes:
    no stall, sends keep their rate, and the lead grows to cover the latency."""
    settle(hand, 10.0)
    lp = scripted(np.full((H, 12), 11.0), delay_s=0.25)
    res = PolicyRunner(lp, hand, {}, RunnerConfig(control_hz=50.0)).run(duration_s=3.0)
    st = res.stats
    print(st)
    assert res.stop_reason == "duration"
    assert st.latency_ms_p50 >= 250 and st.chunks >= 3
    assert st.stalls == 0 and st.send_hz >= 40, st
    assert st.lead_steps >= 2  # ceil(1.2 * 0.25 / 0.15)


def test_a_stuck_model_stalls_and_stops_the_hand(hand: DeltaHand) -> None:
    settle(hand, 10.0)
    # downsample 1: the chunk covers (16 - 2) * 50 ms = 0.7 s; each inference takes 1.5 s.
    lp = scripted(np.full((H, 12), 10.5), delay_s=1.5, downsample=1)
    res = PolicyRunner(lp, hand, {}, RunnerConfig(control_hz=50.0, max_stall_s=0.3, first_chunk_timeout_s=5)).run(
        duration_s=10
    )
    assert res.stop_reason == "stalled" and res.stats.stalls == 1 and res.held, res
    assert res.stats.duration_s < 4.0


def test_actions_are_clipped_to_the_boards_limits(hand: DeltaHand) -> None:
    settle(hand, 10.0)
    hand.idle()  # limits change only out of POSITION mode
    hand.set_limits(min_mm=2.0, max_mm=12.0)
    hand.position_mode()
    try:
        lp = scripted(np.full((H, 12), 19.0))  # inside the stroke, outside the limits
        res = PolicyRunner(lp, hand, {}, RunnerConfig(control_hz=50.0)).run(duration_s=1.0)
        assert res.stop_reason == "duration" and res.stats.clipped_sends == res.stats.sends > 0
        st = hand.wait_for(m.JointState, timeout=1.0)
        assert max(st.target_um) <= 12_000
    finally:
        hand.idle()
        hand.set_limits(min_mm=0.0, max_mm=20.0)
        hand.position_mode()


@dataclass(frozen=True)
class _Frame:
    image: np.ndarray
    index: int
    capture_time: float


class FreezableCamera:
    def __init__(self) -> None:
        self.frozen_at: float | None = None
        self.n = 0
        self.lock = threading.Lock()

    def latest(self) -> _Frame:
        with self.lock:
            self.n += 1
            t = self.frozen_at if self.frozen_at is not None else time.monotonic()
            return _Frame(np.zeros((24, 32, 3), np.uint8), self.n, t)


def test_a_frozen_camera_stops_the_hand_holding_its_pose(hand: DeltaHand) -> None:
    settle(hand, 10.0)
    lp = with_camera(np.linspace(10.0, 16.0, H)[:, None].repeat(12, 1))
    cam = FreezableCamera()
    # A generous state age: only the camera may stop this run, even on a loaded machine.
    config = RunnerConfig(control_hz=50.0, max_frame_age_s=0.2, max_state_age_s=2.0)
    runner = PolicyRunner(lp, hand, {"in_hand": cam}, config)
    runner.start()
    time.sleep(0.6)
    assert runner.running, runner.wait(timeout=0.0)
    cam.frozen_at = time.monotonic()
    res = runner.wait(timeout=3.0)
    assert res is not None and res.stop_reason == "stale_camera" and res.held, res
    assert "in_hand" in res.detail
    stopped_at = time.monotonic() - cam.frozen_at
    assert stopped_at < 0.2 + 0.8  # the limit, a few control ticks and the hold's round trips
    # Held: the target is the measured pose, in POSITION mode, and nothing moves any more.
    st = hand.wait_for(m.JointState, timeout=1.0)
    assert m.Mode(st.mode) == m.Mode.POSITION
    before = hand.positions_mm()
    time.sleep(0.3)
    assert np.max(np.abs(hand.positions_mm() - before)) < 0.3


def test_a_silent_joint_state_stream_stops_the_hand(hand: DeltaHand) -> None:
    settle(hand, 10.0)
    lp = scripted(np.full((H, 12), 11.0))
    runner = PolicyRunner(lp, hand, {}, RunnerConfig(control_hz=50.0, max_state_age_s=0.1))
    runner.start()
    time.sleep(0.5)
    rate = hand.get_param("STATE_HZ")
    hand.set_param("STATE_HZ", 0)
    try:
        res = runner.wait(timeout=3.0)
        assert res is not None and res.stop_reason == "stale_state", res
        assert "JOINT_STATE" in res.detail
    finally:
        hand.set_param("STATE_HZ", rate)
    hand.position_mode()


def test_stop_from_another_thread(hand: DeltaHand) -> None:
    settle(hand, 10.0)
    runner = PolicyRunner(scripted(np.full((H, 12), 12.0)), hand, {}, RunnerConfig(control_hz=50.0))
    runner.start()
    time.sleep(0.8)
    res = runner.stop()
    assert res.stop_reason == "stopped" and res.held and not runner.running
    assert res.stats.sends > 10


def test_missing_camera_is_a_clear_error(hand: DeltaHand) -> None:
    lp = with_camera(np.zeros((H, 12)))
    with pytest.raises(ValueError, match="missing \\['in_hand'\\]"):
        PolicyRunner(lp, hand, {}, RunnerConfig())
    with pytest.raises(ValueError, match="control_hz"):
        RunnerConfig(control_hz=0)


def test_cli_run_on_the_virtual_hand(tmp_path: Path) -> None:
    """`tilde-policy run` end to end: a checkpoint with a camera, the virtual hand, its FK camera."""
    from tilde_policy.cli import main

    rb = make_replay_buffer(tmp_path / "rb.zarr", n_episodes=2, lengths=20, image_size=(60, 80), cameras=("in_hand",))
    assert main([
        "train", "--data", str(rb), "--out", str(tmp_path / "run"), "--policy", "dp", "--steps", "2",
        "--batch-size", "4", "--warmup-steps", "1", "--image-size", "48", "64", "--no-progress",
        "--model-opt", "down_dims=[16,32]", "--model-opt", "encoder_width=8", "--model-opt", "step_embed_dim=16",
    ]) == 0  # fmt: skip
    log = tmp_path / "run.jsonl"
    with VirtualDeltaHand(mode="realtime") as sim:
        rc = main([
            "run", "--checkpoint", str(tmp_path / "run"), "--deltahand", sim.host, "--camera", "in_hand=virtual",
            "--duration", "1.5", "--log", str(log), "--threads", "1", "--view-save", str(tmp_path / "run.rrd"),
        ])  # fmt: skip
    assert rc == 0
    stop = open_log(log)[-1]
    assert stop["event"] == "stop" and stop["reason"] == "duration" and stop["held"] and stop["stats"]["sends"] > 30
    # --view: the policy's targets as every joint's action series (one row per send), the joints, its camera.
    from rerun.chunk import RrdReader

    rows: dict[str, int] = {}
    for chunk in RrdReader(tmp_path / "run.rrd").stream().to_chunks():
        if not chunk.is_static:
            rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    assert all(rows[f"/deltahand/joint/{j:02d}/action"] == stop["stats"]["sends"] for j in range(12)), rows
    assert rows["/deltahand/joint/11/position"] > 250 and rows["/deltahand/fingertips"] > 30
    assert rows["/camera/in_hand"] > 10
