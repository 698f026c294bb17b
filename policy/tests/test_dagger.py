"""DAgger end to end on the virtual rig: a tiny trained policy drives the virtual DeltaHand
(in-hand camera drawn from its joints); a scripted person presses the pause key, matches
the TeleHand to the hand's held pose, corrects, gives back; the correction is recorded,
tagged "dagger", built into a buffer and fine-tuned on with the demos.

Plus the triggers on their own (keys per phase, the slider gesture)."""

from __future__ import annotations

import threading
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
import zarr
from fixtures import make_replay_buffer

from tilde_policy.cli import main
from tilde_policy.config.configuration_runner import RunnerConfig
from tilde_policy.dagger import (
    DAGGER_TAG,
    AnyTrigger,
    DaggerConfig,
    DaggerEvent,
    DaggerSession,
    DaggerStatus,
    GestureTrigger,
    KeyTrigger,
    Phase,
    build_corrections,
)
from tilde_policy.runner import infer_actions, load_policy
from tilde_policy.runner.observation import Observation
from tilde_sdk.camera import Camera
from tilde_sdk.clients.deltahand import DeltaHand
from tilde_sdk.clients.telehand import TeleHand
from tilde_sdk.dataset import ReplayBuffer
from tilde_sdk.protocol import messages as m
from tilde_sdk.recorder import ACTIONS, JOINT_STATE, SLIDERS, EpisodeKey, QueueKeys, list_episodes, load_episode
from tilde_sdk.recorder.desired import resolve_source
from tilde_sdk.sim.hand_camera import hand_camera
from tilde_sdk.sim.rig import VirtualRig
from tilde_sdk.twin import TwinMode

torch.set_num_threads(1)

TINY = [
    "--image-size", "16", "24", "--horizon", "8", "--n-action-steps", "4", "--downsample", "2",
    "--model-opt", "down_dims=[16,32]", "--model-opt", "encoder_width=8", "--model-opt", "step_embed_dim=16",
    "--model-opt", "num_inference_steps=4",
]  # fmt: skip
COMMON = ["--batch-size", "4", "--warmup-steps", "1", "--val-every", "100", "--no-progress", "--threads", "1"]
HOLD_S = 0.3
START_MM = 4.0  # where the person's sliders rest while the policy drives: far from the hand


def demos(path: Path) -> Path:
    """The fixture buffer with joint values a hand can reach (about 8..12 mm)."""
    make_replay_buffer(path, 3, [40, 30, 36], (24, 32), 0, cameras=("in_hand",))
    root = zarr.open_group(str(path), mode="r+")
    for key in ("state", "action", "target"):
        arr = root["data/" + key]
        assert isinstance(arr, zarr.Array)
        n = arr.shape[0]
        t = np.arange(n, dtype=np.float64)[:, None] / 20.0 + (0.05 if key != "state" else 0.0)
        arr[:] = (10.0 + 2.0 * np.sin(t + np.arange(12)[None, :])).astype(np.float32)
    return path


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(demos buffer, run dir of a dp policy trained on it for 2 steps)."""
    tmp = tmp_path_factory.mktemp("dagger-policy")
    data = demos(tmp / "demos.zarr")
    out = tmp / "dp"
    assert (
        main(["train", "--data", str(data), "--out", str(out), "--policy", "dp", "--steps", "2", *TINY, *COMMON]) == 0
    )
    return data, out


class Person:
    """The scripted person at the keyboard and the TeleHand, on their own thread; every
    wait is bounded and a failure presses STOP, so the session always ends."""

    def __init__(self, rig: VirtualRig, tele: TeleHand, hand: DeltaHand, keys: QueueKeys) -> None:
        self.rig, self.tele, self.hand, self.keys = rig, tele, hand, keys
        self.events: defaultdict[str, threading.Event] = defaultdict(threading.Event)
        self.statuses: list[DaggerStatus] = []
        self.marks: dict[str, float] = {}
        self.samples: list[tuple[float, np.ndarray[Any, Any], np.ndarray[Any, Any]]] = []  # (t, tele, hand)
        self.error: BaseException | None = None
        self.final = np.zeros(12)  # where the correction left the sliders
        self.cam: Camera | None = None

    def on_status(self, s: DaggerStatus) -> None:
        self.statuses.append(s)
        self.events[s.event].set()

    def wait(self, event: str, timeout: float = 20.0) -> None:
        if not self.events[event].wait(timeout):
            raise AssertionError(f"no {event!r} status within {timeout} s")

    def run(self, script: Callable[[Person], None]) -> threading.Thread:
        def body() -> None:
            try:
                script(self)
            except BaseException as exc:
                self.error = exc
            finally:
                self.keys.press(EpisodeKey.STOP)

        th = threading.Thread(target=body, name="person", daemon=True)
        th.start()
        return th

    def sample(self, seconds: float) -> None:
        """TeleHand and DeltaHand joints side by side, every 20 ms."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            s, j = self.tele.latest(m.Sliders), self.hand.latest(m.JointState)
            if s is not None and j is not None:
                tele_mm = np.asarray(s.joint_um) / 1000.0
                self.samples.append((time.monotonic(), tele_mm, np.asarray(j.position_um) / 1000.0))
            time.sleep(0.02)


def _until(what: str, cond: Callable[[], bool], timeout: float = 20.0) -> None:
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            raise AssertionError(f"not {what} within {timeout} s")
        time.sleep(0.02)


def _take_over_and_match(p: Person) -> np.ndarray[Any, Any]:
    p.marks.setdefault("take_over", time.monotonic())  # the first take-over is the one checked
    p.keys.press(EpisodeKey.NEXT)
    p.wait("handover")
    time.sleep(0.6)  # the sliders are still far off: the handover must wait
    assert not p.events["engaged"].is_set()
    pose = p.hand.positions_mm()  # the pose the paused hand holds
    p.marks.setdefault("matched_move", time.monotonic())
    p.rig.operator.set_joints_mm(list(pose))
    p.wait("engaged")
    return pose


def _correct(p: Person, discard_another: bool) -> None:
    p.wait("policy")
    time.sleep(1.5)  # the policy drives for a while
    pose = _take_over_and_match(p)
    p.marks["engaged"] = time.monotonic()
    # The correction: each joint swings around the held pose, then settles 2.5 mm toward mid-stroke.
    offset = 2.5 * np.sign(10.0 - pose + 1e-9)
    sign = (-1.0) ** np.arange(12)

    def motion(t: float) -> list[float]:
        w = min(t / 1.5, 1.0)
        return [float(v) for v in pose + w * offset + 1.5 * np.sin(2 * np.pi * 0.7 * t) * (1 - w) * sign]

    p.rig.operator.play(motion)
    p.sample(2.0)
    p.rig.operator.pause()
    p.marks["final_pose"] = time.monotonic()
    p.final = pose + offset
    p.sample(0.5)
    p.marks["give_back"] = time.monotonic()
    p.keys.press(EpisodeKey.NEXT)
    p.wait("resumed")
    p.marks["resumed"] = time.monotonic()
    time.sleep(1.5)  # the policy drives again
    for e in ("handover", "engaged", "resumed"):
        p.events[e].clear()
    if discard_another:  # a second take-over, thrown away: its index is used again
        _take_over_and_match(p)
        time.sleep(0.5)
        p.keys.press(EpisodeKey.DISCARD)
    else:  # the camera stalls: the runner stops by itself, the hand holds, the person corrects
        assert p.cam is not None
        p.cam.stop()
        _until("the runner stopped", lambda: any("runner stopped" in s.message for s in p.statuses))
        time.sleep(0.5)  # a hand stopped mid-motion settles first (it overshoots by up to ~1 mm)
        held = p.hand.positions_mm()
        time.sleep(0.4)
        assert np.abs(p.hand.positions_mm() - held).max() < 0.2  # held, not driven
        p.cam.start()
        p.cam.wait_first(5.0)
        _take_over_and_match(p)
        time.sleep(0.5)
        p.keys.press(EpisodeKey.NEXT)
    p.wait("resumed")
    time.sleep(1.0)


@pytest.mark.parametrize("mode", ["direct", "relay"])
def test_dagger_flow_end_to_end(
    mode: TwinMode, trained: tuple[Path, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    demos_rb, run_dir = trained
    lp = load_policy(run_dir)
    keys = QueueKeys()
    root = tmp_path / "corrections"
    cfg = DaggerConfig(root, task="dagger test", mode=mode, threshold_mm=1.0, hold_s=HOLD_S, handover_timeout_s=20)
    sends: list[tuple[float, str]] = []  # every SET_TARGETS the host sends, and from which thread
    with (
        VirtualRig(wired=mode == "direct") as r,
        TeleHand(r.telehand_port, timeout=2.0) as tele,
        DeltaHand(r.deltahand_port, timeout=2.0) as hand,
        hand_camera(hand) as cam,
    ):
        r.operator.set_joints_mm([START_MM] * 12)
        real_set_targets = hand.set_targets

        def spy(targets: Any, *, clip: bool = False) -> tuple[int, ...]:
            sends.append((time.monotonic(), threading.current_thread().name))
            return real_set_targets(targets, clip=clip)

        monkeypatch.setattr(hand, "set_targets", spy)
        cam.wait_first(5.0)
        person = Person(r, tele, hand, keys)
        person.cam = cam
        session = DaggerSession(
            lp,
            hand,
            tele,
            cfg,
            trigger=KeyTrigger(keys),
            cameras=[cam],
            # Loose staleness limits: a loaded host delays the simulators' streams; a stopped camera
            # still trips them.
            runner_config=RunnerConfig(control_hz=50.0, max_stall_s=5.0, max_state_age_s=1.0, max_frame_age_s=1.0),
            on_status=person.on_status,
        )
        th = person.run(lambda p: _correct(p, discard_another=mode == "relay"))
        t0 = time.monotonic()
        result = session.run()
        session_s = time.monotonic() - t0
        th.join(5.0)
        assert hand.mode() == m.Mode.POSITION  # left holding
    if person.error is not None:
        raise person.error
    print(f"{mode}: session {session_s:.1f} s: {result.summary()}; runner stops: {result.runner_stops}")

    # -- the policy ran, paused for each correction, and resumed
    assert result.stopped_by == "stop", result.error
    assert len(result.segments) == 3 and len(result.corrections) == 2
    corr = result.corrections[0]
    runner_sends = [t for t, name in sends if name == "policy-runner"]
    for before, after, c in zip(result.segments[:-1], result.segments[1:], result.corrections, strict=True):
        assert before.ended_by in ("take over", "runner") and before.sends > 20, before
        assert after.sends > 20 and after.first_send > c.released_at, after
        during = [t for t in runner_sends if before.stopped_at < t < after.started_at]
        assert not during, f"{len(during)} SET_TARGETS from the runner while paused"
        assert before.stopped_at <= c.paused_at < c.matched_at < c.engaged_at <= c.started_at < c.ended_at
    assert result.segments[0].stopped_at >= person.marks["take_over"]
    assert any(t > corr.released_at for t in runner_sends)  # resumed after the give-back

    # -- the handover waited for the match, held for hold_s
    handover = [s.handover for s in person.statuses if s.handover is not None]
    assert handover and not handover[0].mismatch.ok and handover[0].mismatch.max_abs_mm > 3.0
    assert corr.matched_at >= person.marks["matched_move"] + HOLD_S
    assert corr.engage_initial_mm < 2.0 and corr.handover_s > 0.6

    # -- the hand followed the TeleHand during the correction
    following = [(tl, h) for t, tl, h in person.samples if t > person.marks["engaged"] + 0.3]
    err = np.array([np.abs(tl - h).max() for tl, h in following])
    span = np.ptp(np.array([h for _, _, h in person.samples]), axis=0)  # from the held pose on
    p95 = np.percentile(err, 95)
    print(f"follow error: median {np.median(err):.2f} mm, p95 {p95:.2f} mm; smallest span {span.min():.1f} mm")
    assert span.min() > 2.0  # it moved with the sliders, not held
    assert np.median(err) < 1.0 and np.percentile(err, 95) < 2.5
    settled = [np.abs(h - person.final).max() for t, _, h in person.samples if t > person.marks["final_pose"] + 0.35]
    assert settled and max(settled) < 0.5

    # -- the correction episode: complete, tagged, holding the correction's samples
    assert corr.kept and corr.complete and corr.path == root / "episode_000000"
    with load_episode(corr.path) as ep:
        meta = ep.meta
        assert ep.complete and DAGGER_TAG in meta["tags"] and meta["task"] == "dagger test"
        assert meta["dagger"]["mode"] == mode and meta["dagger"]["policy"] == lp.source
        js, sl = ep.stream(JOINT_STATE), ep.stream(SLIDERS)
        assert len(js) > 100 and len(sl) > 50 and len(ep.cameras["in_hand"]) > 20
        assert js["host_time"][0] >= corr.engaged_at - 0.05 and js["host_time"][-1] <= corr.ended_at + 0.05
        assert corr.duration_s > 2.0
        assert np.abs(js["position_um"][-1] / 1000.0 - person.final).max() < 0.5
        if mode == "relay":  # the relayed targets are the episode's actions
            acts = ep.stream(ACTIONS)
            assert len(acts) > 100 and resolve_source(ep) == "actions"
            assert np.abs(acts["target_um"][-1] / 1000.0 - person.final).max() < 0.1
    second = result.corrections[1]
    if mode == "relay":  # thrown away
        assert not second.kept and second.index == 1 and second.path.parent.name == "discarded"
        assert result.saved == [corr.path] and list_episodes(root) == [corr.path]
        assert [s.ended_by for s in result.segments] == ["take over", "take over", "stop"] and not result.runner_stops
    else:  # after the runner stopped by itself on the stalled camera
        assert [s.ended_by for s in result.segments] == ["take over", "runner", "stop"]
        assert result.segments[1].result.stop_reason == "stale_camera" and len(result.runner_stops) == 1
        assert second.kept and second.complete and list_episodes(root) == [corr.path, second.path]

    # -- the corrections' buffer, and a fine-tune on demos + corrections
    built = build_corrections(root, tmp_path / "corrections.zarr", like=demos_rb)
    rb = ReplayBuffer(tmp_path / "corrections.zarr")
    assert rb.n_episodes == len(result.saved) and built.steps > 30
    assert all(rb.episode_meta(i)["tags"] == list(cfg.tags) for i in range(rb.n_episodes))
    assert rb["img_in_hand"].shape[1:] == (24, 32, 3) and rb.rate_hz == 20.0
    ft = tmp_path / "ft"
    args = ["finetune", "--from", str(run_dir), "--data", str(demos_rb), str(tmp_path / "corrections.zarr")]
    assert main([*args, "--out", str(ft), "--steps", "2", *COMMON]) == 0
    tuned = load_policy(ft)
    assert tuned.source != lp.source
    frame = np.zeros((240, 320, 3), np.uint8)
    obs = Observation(time.monotonic(), np.full(12, 10.0), 0.0, {"in_hand": frame}, {"in_hand": 0.0})
    actions = infer_actions(tuned, [obs, obs], torch.device("cpu"))
    assert actions.shape == (7, 12) and np.isfinite(actions).all()


def _hand_mm(rig: VirtualRig) -> np.ndarray[Any, Any]:
    """The virtual DeltaHand's joints from its simulator (the CLI holds its only host link)."""
    return np.asarray(rig.deltahand_sim.positions_um(), dtype=np.float64) / 1000.0


def test_cli_dagger_by_gesture_on_the_virtual_rig(trained: tuple[Path, Path], tmp_path: Path) -> None:
    """`tilde-policy dagger` with no terminal: the TeleHand gesture (joint 11 pushed to its
    end) takes over and gives back; the session ends at --duration and builds the buffer."""
    demos_rb, run_dir = trained
    out, built = tmp_path / "corr", tmp_path / "corr.zarr"
    with VirtualRig() as r:
        r.operator.set_joints_mm([START_MM] * 12)
        failures: list[BaseException] = []

        def person() -> None:
            try:
                _until("driven by the policy", lambda: np.abs(_hand_mm(r) - 10.0).max() > 0.3)  # it starts at 10
                time.sleep(1.0)
                r.operator.set_joints_mm([START_MM] * 11 + [20.0])  # the gesture: take over
                time.sleep(0.8)
                pose = _hand_mm(r)
                r.operator.set_joints_mm(list(pose))  # match the held pose
                time.sleep(1.5)  # the hold, the link check, the engage
                moved = np.clip(pose + 1.5, 2.0, 18.0)
                r.operator.set_joints_mm(list(moved))
                _until("following", lambda: np.abs(_hand_mm(r) - moved).max() < 0.3)
                r.operator.set_joints_mm([*moved[:11], 20.0])  # the gesture: give back
            except BaseException as exc:
                failures.append(exc)

        th = threading.Thread(target=person, daemon=True)
        th.start()
        args = ["dagger", "--checkpoint", str(run_dir), "--deltahand", r.deltahand_port, "--camera", "virtual"]
        args += ["--telehand", r.telehand_port, "--out", str(out), "--gesture-joint", "11", "--gesture-hold", "0.3"]
        args += ["--hold-s", "0.3", "--duration", "9", "--build", str(built), "--like", str(demos_rb)]
        assert main([*args, "--max-state-age", "1.0", "--max-frame-age", "1.0", "--threads", "1"]) == 0
        th.join(5.0)
    assert not failures, failures
    (episode,) = list_episodes(out)
    with load_episode(episode) as ep:
        assert ep.complete and ep.meta["tags"] == ["dagger"] and "gesture" in ep.meta["end_reason"]
        assert ep.meta["end_reason"].startswith("give_back")
    assert ReplayBuffer(built).n_episodes == 1


# ------------------------------------------------------------------------------------------- triggers


def test_key_trigger_maps_keys_per_phase() -> None:
    keys = QueueKeys()
    trig = KeyTrigger(keys)
    cases: list[tuple[EpisodeKey, Phase, DaggerEvent | None]] = [
        (EpisodeKey.NEXT, "policy", DaggerEvent.TAKE_OVER),
        (EpisodeKey.NEXT, "handover", None),
        (EpisodeKey.NEXT, "correction", DaggerEvent.GIVE_BACK),
        (EpisodeKey.DISCARD, "policy", None),
        (EpisodeKey.DISCARD, "handover", DaggerEvent.DISCARD),
        (EpisodeKey.RERECORD, "correction", DaggerEvent.DISCARD),
        (EpisodeKey.STOP, "policy", DaggerEvent.STOP),
        (EpisodeKey.STOP, "correction", DaggerEvent.STOP),
    ]
    for key, phase, want in cases:
        keys.press(key)
        assert trig.poll(phase) is want, (key, phase)
    assert trig.poll("policy") is None  # a key dropped in the wrong phase is not kept


class _FakeTele:
    """latest_received(Sliders) of a TeleHand, from a settable joint value."""

    def __init__(self) -> None:
        self.mm = 10.0

    def latest_received(self, _kind: type) -> Any:
        from tilde_sdk.link.subscriptions import Received

        um = tuple([10000] * 11 + [round(self.mm * 1000)])
        return Received(time.monotonic(), 0, m.Sliders(joint_um=um))


def test_gesture_fires_once_per_hold_and_rearms_on_release() -> None:
    tele = _FakeTele()
    g = GestureTrigger(tele, joint=11, threshold_mm=19.5, hold_s=0.15)  # type: ignore[arg-type]
    assert g.poll("policy") is None
    tele.mm = 19.8
    assert g.poll("policy") is None  # the hold starts
    time.sleep(0.2)
    assert g.poll("policy") is DaggerEvent.TAKE_OVER and g.fired_since is not None
    time.sleep(0.2)
    assert g.poll("correction") is None  # still held: one push, one event
    tele.mm = 12.0
    assert g.poll("correction") is None
    tele.mm = 19.9
    g.poll("handover")
    time.sleep(0.2)
    assert g.poll("handover") is None  # matching: means nothing, stays armed
    assert g.poll("correction") is DaggerEvent.GIVE_BACK
    keys = QueueKeys()
    both = AnyTrigger(KeyTrigger(keys), GestureTrigger(tele, joint=11, hold_s=0.0))  # type: ignore[arg-type]
    keys.press(EpisodeKey.STOP)
    assert both.poll("policy") is DaggerEvent.STOP and both.last == "key"


def test_config_always_tags_dagger(tmp_path: Path) -> None:
    cfg = DaggerConfig(tmp_path, tags=("round-2",))
    assert cfg.tags == ("dagger", "round-2")
    with pytest.raises(ValueError, match="mode"):
        DaggerConfig(tmp_path, mode="twin")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="tags"):
        DaggerConfig(tmp_path, tags="dagger")  # type: ignore[arg-type]
