"""The Rerun view (tilde_sdk.tools.view, `--view`, `tilde view`): what is logged, read back from the
.rrd with rerun's own reader; entity paths, row counts, values and timestamps, not pixels.

The rig test runs `tilde teleop` and `tilde record` with `--view-save` on the virtual rig (the
simavr TeleHand relayed to the virtual DeltaHand), then `tilde view` on the episode recorded."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest
from rrd_readback import Entity, read_rrd

from tilde_sdk.camera.base import Frame
from tilde_sdk.cli import main
from tilde_sdk.hand.kinematics import HandKinematics
from tilde_sdk.link.subscriptions import Received
from tilde_sdk.protocol import Message
from tilde_sdk.protocol import messages as m
from tilde_sdk.recorder import JOINT_STATE, SLIDERS, load_episode
from tilde_sdk.recorder.reader import Episode
from tilde_sdk.recorder.sources import FrameLike
from tilde_sdk.sim.rig import VirtualRig, sine_pose
from tilde_sdk.tools.view import LiveView, ViewLogger, open_view, view_episode

JOINT_SERIES = [f"deltahand/joint/{j:02d}/{s}" for j in range(12) for s in ("position", "target")]
ACTION_SERIES = [f"deltahand/joint/{j:02d}/action" for j in range(12)]
SLIDER_SERIES = [f"telehand/joint/{j:02d}/slider" for j in range(12)]
STALL = 1 << int(m.FaultCode.STALL)


def joint_rows(n: int, t0: float, mcu0: int) -> dict[str, np.ndarray]:
    i = np.arange(n)
    pos = 10.0 + 3.0 * np.sin(0.05 * i[:, None] + np.arange(12))
    flags = np.where((i >= 30) & (i < 90), STALL, 0)
    return {
        "host_time": t0 + 0.004 * i + 0.0005 * (i % 3),  # receive jitter
        "mcu_us": (mcu0 + 4000 * i) % (1 << 32),
        "position_mm": pos,
        "target_mm": pos + 0.25,
        "fault_flags": flags,
    }


def test_the_logger_sends_what_it_was_given(tmp_path: Path) -> None:
    origin = 100.0
    js = joint_rows(120, origin + 0.5, (1 << 32) - 100_000)  # the board's u32 clock wraps at row 25
    t_sl = origin + 0.001 * np.arange(200)
    sl_mm = np.tile(np.linspace(0.0, 20.0, 12), (200, 1))
    rgb = np.zeros((48, 64, 3), np.uint8)
    rgb[:, :, 0] = np.arange(64, dtype=np.uint8)[None, :] * 4
    with open_view("unit", save=tmp_path / "v.rrd", cameras=["in_hand"]) as rec:
        lg = ViewLogger(rec, origin=origin)
        lg.fault_seen(m.Fault(mcu_time_us=0, fault=int(m.FaultCode.STALL), joint=4, detail=0, fault_flags=STALL))
        for part in (slice(0, 50), slice(50, 120)):  # two batches, as the live view sends them
            lg.joint_states(*(v[part] for v in js.values()))
        lg.sliders(t_sl, 5_000_000 + 1000 * np.arange(200), sl_mm)
        lg.actions(origin + 0.02 * np.arange(10), np.full((10, 12), 7.5))
        lg.image("in_hand", origin + 0.25, rgb)
    got = read_rrd(tmp_path / "v.rrd")

    expected = {*JOINT_SERIES, *ACTION_SERIES, *SLIDER_SERIES}
    expected |= {"deltahand/fingertips", "telehand/fingertips", "deltahand/faults", "camera/in_hand"}
    assert set(got) - {"__properties"} == expected
    for j in (0, 5, 11):
        pos = got[f"deltahand/joint/{j:02d}/position"]
        assert pos.rows == 120 and np.allclose(pos.scalars(), js["position_mm"][:, j])
        assert np.allclose(got[f"deltahand/joint/{j:02d}/target"].scalars(), js["target_mm"][:, j])
        assert np.allclose(pos.time("host_time"), js["host_time"] - origin, atol=1e-9)
        clock = pos.time("deltahand_clock")
        assert np.allclose(np.diff(clock), 0.004, atol=1e-9)  # unwrapped across the u32 wrap and the batches
        assert pos.static["SeriesLines:names"] == [f"joint {j:02d} position"]
        assert np.allclose(got[f"telehand/joint/{j:02d}/slider"].scalars(), sl_mm[:, j])
    assert "deltahand_clock" not in got["telehand/joint/00/slider"].times
    act = got["deltahand/joint/03/action"]
    assert act.rows == 10 and set(act.times) == {"host_time"} and np.allclose(act.scalars(), 7.5)

    tips = got["deltahand/fingertips"]
    t_rel = js["host_time"] - origin
    keep = np.flatnonzero(np.r_[True, np.diff(np.floor(t_rel * 30.0)) > 0])  # the first sample of each 1/30 s
    assert tips.rows == keep.size and 10 <= keep.size <= 20
    assert np.allclose(tips.time("host_time"), t_rel[keep])
    fk = HandKinematics().fk(js["position_mm"][keep])
    assert np.allclose(np.asarray(tips.column("Points3D:positions"), dtype=np.float64), fk, atol=1e-4)
    assert tips.static["Points3D:labels"] == [f"deltahand finger {f}" for f in range(4)]
    assert got["telehand/fingertips"].rows == 6  # 0.2 s of sliders at 30 Hz

    faults = got["deltahand/faults"]
    texts = [row[0] for row in faults.column("TextLog:text")]
    assert texts == [
        "STALL on joint 4 (finger 1, actuator 1): the motor pushed at full effort without moving; it is switched off",
        "STALL cleared",
    ]
    assert [row[0] for row in faults.column("TextLog:level")] == ["ERROR", "INFO"]
    assert np.allclose(faults.time("host_time"), t_rel[[30, 90]])

    cam = got["camera/in_hand"]
    assert cam.rows == 1 and np.allclose(cam.time("host_time"), 0.25)
    assert cam.column("EncodedImage:media_type") == [["image/jpeg"]]
    jpeg = np.asarray(cam.column("EncodedImage:blob")[0][0], np.uint8)  # a blob reads back as its bytes' list
    bgr = cv2.imdecode(jpeg, cv2.IMREAD_COLOR)
    assert bgr is not None
    decoded = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    assert decoded.shape == rgb.shape and np.abs(decoded.astype(int) - rgb).mean() < 4.0


def test_an_episode_on_its_recorded_timeline(tmp_path: Path) -> None:
    """`view_episode` on recorded rows: every row, at its recorded host time from the episode's start;
    faults from the fault bits' changes (an episode keeps no FAULT messages, so no joint)."""
    js = np.zeros(120, JOINT_STATE.dtype)
    rows = joint_rows(120, 50.2, 1_000_000)
    js["host_time"], js["mcu_time_us"], js["fault_flags"] = rows["host_time"], rows["mcu_us"], rows["fault_flags"]
    js["position_um"], js["target_um"] = rows["position_mm"] * 1000, rows["target_mm"] * 1000
    js["fault_flags"][:10] |= 1 << int(m.FaultCode.WATCHDOG)  # latched before the episode began, then cleared
    sl = np.zeros(300, SLIDERS.dtype)
    sl["host_time"], sl["mcu_time_us"] = 50.0 + 0.001 * np.arange(300), 7_000 + 1000 * np.arange(300)
    sl["joint_um"] = 12_345
    ep = Episode(tmp_path, {"start_host_time": 50.0}, {"joint_state": js, "sliders": sl}, {})
    with open_view("episode", save=tmp_path / "e.rrd") as rec:
        sent = view_episode(rec, ep)
    assert sent == {"joint_state": 120, "sliders": 300, "actions": 0}
    got = read_rrd(tmp_path / "e.rrd")
    assert set(got) - {"__properties"} == {*JOINT_SERIES, *SLIDER_SERIES, "deltahand/fingertips",
                                           "telehand/fingertips", "deltahand/faults"}  # fmt: skip
    pos = got["deltahand/joint/07/position"]
    assert pos.rows == 120 and np.allclose(pos.time("host_time"), js["host_time"] - 50.0)
    assert np.allclose(pos.scalars(), js["position_um"][:, 7] / 1000.0)
    assert np.allclose(got["telehand/joint/00/slider"].scalars(), 12.345)
    faults = got["deltahand/faults"]
    assert [row[0] for row in faults.column("TextLog:text")] == [
        "WATCHDOG: no valid target arrived within the watchdog time (already latched)",
        "WATCHDOG cleared",
        "STALL: the motor pushed at full effort without moving; it is switched off",
        "STALL cleared",
    ]
    assert np.allclose(faults.time("host_time"), js["host_time"][[0, 10, 30, 90]] - 50.0)


class FakeBoard:
    """Subscriptions only, as LiveView uses a Device: the test calls the callbacks as a reader thread would."""

    def __init__(self) -> None:
        self.callbacks: dict[type[Message], list[Callable[[Received], None]]] = {}

    def subscribe(self, kind: type[Message], callback: Callable[[Received], None]) -> Callable[[], None]:
        self.callbacks.setdefault(kind, []).append(callback)
        return lambda: self.callbacks[kind].remove(callback)

    def deliver(self, host_time: float, msg: Message) -> None:
        for cb in self.callbacks.get(type(msg), []):
            cb(Received(host_time, 0, msg))


class FakeCamera:
    name, target_fps = "in_hand", 30.0

    def __init__(self) -> None:
        self.callbacks: list[Callable[[FrameLike], None]] = []

    def subscribe(self, callback: Callable[[FrameLike], None]) -> Callable[[], None]:
        self.callbacks.append(callback)
        return lambda: self.callbacks.remove(callback)


def test_the_live_view_sends_every_sample_once_closed(tmp_path: Path) -> None:
    """Whatever arrived before close() is sent, the last batch too (the period here outlasts the test)."""
    hand, tele, cam = FakeBoard(), FakeBoard(), FakeCamera()
    origin = 10.0
    with open_view("live", save=tmp_path / "l.rrd") as rec:
        view = LiveView(ViewLogger(rec, origin=origin), period_s=60.0).start()
        view.attach(hand)
        view.attach(tele)
        view.attach_camera(cam)
        hand.deliver(10.0, m.Fault(fault=int(m.FaultCode.ESTOP), joint=255, fault_flags=1 << int(m.FaultCode.ESTOP)))
        for i in range(100):
            flags = 1 << int(m.FaultCode.ESTOP) if i >= 50 else 0
            hand.deliver(10.0 + 0.004 * i, m.JointState(mcu_time_us=4000 * i, position_um=(i,) * 12, fault_flags=flags))
            tele.deliver(10.0 + 0.004 * i, m.Sliders(mcu_time_us=4000 * i, joint_um=(2 * i,) * 12))
        view.action(np.full(12, 3.0), 10.5)
        for cb in cam.callbacks:
            cb(Frame(np.zeros((24, 32, 3), np.uint8), 0, 10.25))
        view.close()
        assert not any(hand.callbacks.values()) and not cam.callbacks  # unsubscribed
    got = read_rrd(tmp_path / "l.rrd")
    pos = got["deltahand/joint/02/position"]
    assert pos.rows == 100 and np.allclose(pos.scalars(), np.arange(100) / 1000.0)
    assert np.allclose(pos.time("host_time"), 0.004 * np.arange(100)) and view.errors == 0
    assert np.allclose(got["telehand/joint/02/slider"].scalars(), 2 * np.arange(100) / 1000.0)
    assert got["deltahand/joint/02/action"].rows == 1 and got["camera/in_hand"].rows == 1
    assert [row[0] for row in got["deltahand/faults"].column("TextLog:text")] == ["ESTOP: emergency stop requested"]
    assert "telehand/joint/00/position" not in got  # each message to its board's entities


def test_without_rerun_the_view_names_the_extra(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    for name in [n for n in sys.modules if n == "rerun" or n.startswith(("rerun.", "tilde_sdk.tools.view"))]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "rerun", None)  # as if rerun-sdk were not installed
    for argv in (["monitor", "/dev/no-such-port", "--view-save", str(tmp_path / "x.rrd")],
                 ["view", str(tmp_path), "--save", str(tmp_path / "y.rrd")]):  # fmt: skip
        assert main(argv) == 3
        err = " ".join(capsys.readouterr().err.split())  # unwrapped
        assert "pip install 'tilde_sdk[view]'" in err and "no-such-port" not in err  # before any board is opened
    assert not list(tmp_path.iterdir())


def series_ok(ent: Entity, seconds: float, rate_hz: float) -> None:
    """A live series: about `rate_hz` over `seconds`, receive times never going back, values in the stroke."""
    t = ent.time("host_time")
    assert ent.rows == t.size and ent.rows >= 0.5 * rate_hz * seconds, (ent.rows, seconds)
    assert np.all(np.diff(t) >= 0.0)
    v = ent.scalars()
    assert v.size == ent.rows and np.all((v >= -0.5) & (v <= 20.5))


def latest(ent: Entity, t: np.ndarray) -> np.ndarray:
    """`ent`'s value at or before each time in `t` (all of which come after its first)."""
    i = np.searchsorted(ent.time("host_time"), t, side="right") - 1
    assert np.all(i >= 0)
    return ent.scalars()[i]


def test_teleop_record_and_view_on_the_virtual_rig(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("TILDE_REGISTRY_DIR", str(tmp_path / "registry"))
    root = tmp_path / "demos"
    with VirtualRig() as rig:
        rig.operator.play(sine_pose(amplitude_mm=2.0))
        ports = ("--telehand", rig.telehand_port, "--deltahand", rig.deltahand_port)
        t0 = time.monotonic()
        # Relayed, as test_cli's teleop: the direct twin's link check wants more than simavr gives a loaded host.
        rc = main(["teleop", *ports, "--relay", "--seconds", "1.5", "--view-save", str(tmp_path / "teleop.rrd")])
        took = time.monotonic() - t0
        assert rc == 0, capsys.readouterr().err
        rc = main(["record", str(root), "--task", "t", *ports, "--episodes", "1", "--episode-time", "1.0",
                   "--reset-time", "0", "--relay", "--camera", "in_hand=synthetic", "--camera-size", "48x64",
                   "--view-save", str(tmp_path / "record.rrd")])  # fmt: skip
        assert rc == 0, capsys.readouterr().err
    capsys.readouterr()

    live = read_rrd(tmp_path / "teleop.rrd")
    for path in JOINT_SERIES:
        series_ok(live[path], 1.5, 250.0)  # JOINT_STATE at 250 Hz
    for path in SLIDER_SERIES:  # SLIDERS at 1 kHz on an idle host; simavr on a loaded one gives far less
        series_ok(live[path], 1.5, 250.0)
    for path in ACTION_SERIES:  # every relayed frame
        series_ok(live[path], 1.5, 250.0)
    pos = live["deltahand/joint/04/position"]
    span = pos.time("host_time")[-1] - pos.time("host_time")[0]
    assert 1.5 <= span <= took + 0.5  # from engaging to the end of --seconds
    # The board's own clock: increasing, in seconds like the host's (a loaded host slows the simulator's clock).
    clock = pos.time("deltahand_clock")
    assert np.all(np.diff(clock) > 0) and 0.75 * span <= clock[-1] - clock[0] <= 1.25 * span
    assert live["deltahand/fingertips"].rows >= 0.5 * 30 * 1.5
    # What was sent is what the sliders said, and the hand is near it: each value against the other
    # series' latest value at or before its time.
    act, sl = live["deltahand/joint/04/action"], live["telehand/joint/04/slider"]
    assert np.median(np.abs(act.scalars() - latest(sl, act.time("host_time")))) < 0.1
    following = pos.time("host_time") > act.time("host_time")[0] + 0.3
    assert np.median(np.abs(pos.scalars()[following] - latest(act, pos.time("host_time")[following]))) < 1.0

    # `tilde record --view` and `tilde view` of what it recorded: the same entities, every recorded row.
    rc = main(["view", str(root / "episode_000000"), "--save", str(tmp_path / "episode.rrd")])
    assert rc == 0, capsys.readouterr().err
    recorded, replayed = read_rrd(tmp_path / "record.rrd"), read_rrd(tmp_path / "episode.rrd")
    assert set(recorded) == set(replayed) and "camera/in_hand" in replayed and set(live) <= set(replayed)
    with load_episode(root / "episode_000000") as ep:
        rows = ep.stream(JOINT_STATE)
        start = float(ep.meta["start_host_time"])
        frames = len(ep.cameras["in_hand"])
        n_actions = ep.actions.size
    pos = replayed["deltahand/joint/04/position"]
    assert pos.rows == rows.size >= 125 and np.allclose(pos.time("host_time"), rows["host_time"] - start)
    assert np.allclose(pos.scalars(), rows["position_um"][:, 4] / 1000.0)
    assert replayed["deltahand/joint/04/action"].rows == n_actions > 0
    assert replayed["camera/in_hand"].rows == frames > 0
    assert recorded["deltahand/joint/04/position"].rows >= rows.size  # the live view saw the episode and more
