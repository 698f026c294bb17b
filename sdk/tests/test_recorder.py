"""The recorder: record framing, writer threads, rates, keys and episode management.

Sessions record from the virtual DeltaHand (the real firmware core, JOINT_STATE at
250 Hz over a pty), a scripted TeleHand on a pty (SLIDERS through the real Device)
and a fake camera that matches tilde_sdk.camera's API. FakeCamera and FakeTeleHand
are shared with test_recorder_crash.py.
"""

from __future__ import annotations

import json
import os
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest
from pty_board import PtyBoard

from tilde_sdk.link.device import Device
from tilde_sdk.protocol import Message
from tilde_sdk.protocol import messages as m
from tilde_sdk.recorder import (
    ACTIONS,
    JOINT_STATE,
    SLIDERS,
    EpisodeKey,
    EpisodeWriter,
    QueueKeys,
    RecordingSession,
    ResumeMismatchError,
    SessionConfig,
    SessionStatus,
    TerminalKeys,
    WriterConfig,
    check_rates,
    list_episodes,
    load_episode,
    parse_keys,
    stream_rate,
)
from tilde_sdk.recorder import writer as writer_module
from tilde_sdk.recorder.episode_format import DATASET_FILE, DISCARDED_DIR
from tilde_sdk.recorder.reader import load_stream
from tilde_sdk.recorder.records import FILE_MAGIC, RecordFile, scan
from tilde_sdk.recorder.writer import encode_jpeg
from tilde_sdk.sim import VirtualDeltaHand

# ---- fakes shared with the crash tests -------------------------------------------


def stripes(index: int, height: int = 48, width: int = 64) -> npt.NDArray[np.uint8]:
    """A frame showing the low 8 bits of `index` as 8 black/white stripes (survives JPEG)."""
    img = np.zeros((height, width, 3), np.uint8)
    w = width // 8
    for bit in range(8):
        if index >> bit & 1:
            img[:, bit * w : (bit + 1) * w] = 255
    return img


def read_stripes(img: npt.NDArray[np.uint8]) -> int:
    w = img.shape[1] // 8
    return sum(1 << b for b in range(8) if img[:, b * w : (b + 1) * w].mean() > 127)


@dataclass(frozen=True)
class Frame:
    image: npt.NDArray[np.uint8]
    index: int
    capture_time: float


class FakeCamera:
    """The camera API the recorder codes against: frames on the camera's own thread."""

    def __init__(self, name: str, fps: float = 30.0, skip_every: int = 0) -> None:
        self.name = name
        self.target_fps = fps
        self.skip_every = skip_every  # drop every n-th capture, as a struggling camera would
        self._callbacks: list[Callable[[Frame], None]] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"fake-camera {name}", daemon=True)
        self._thread.start()

    def subscribe(self, callback: Callable[[Frame], None]) -> Callable[[], None]:
        with self._lock:
            self._callbacks.append(callback)

        def unsubscribe() -> None:
            with self._lock:
                self._callbacks.remove(callback)

        return unsubscribe

    def _run(self) -> None:
        index = 0
        next_t = time.monotonic()
        while not self._stop.is_set():
            if not (self.skip_every and index % self.skip_every == self.skip_every - 1):
                frame = Frame(stripes(index), index, time.monotonic())
                with self._lock:
                    callbacks = list(self._callbacks)
                for cb in callbacks:
                    cb(frame)
            index += 1
            next_t += 1.0 / self.target_fps
            time.sleep(max(0.0, next_t - time.monotonic()))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)


class FakeTeleHand(PtyBoard):
    """A TeleHand on the master side of a pty: HELLO/INFO, PING, CONFIG_GET, and SLIDERS
    at `hz` with joint_um[0] counting the frames."""

    def __init__(self, hz: float = 100.0) -> None:
        super().__init__(
            m.Info(0, int(m.BoardKind.TELEHAND), 0, 2, 0, m.PROTOCOL_VERSION, m.SCHEMA_HASH), name="fake-telehand"
        )
        self.hz = hz
        self.count = 0
        self.next_t = self.t0

    def handle(self, msg: Message, seq: int) -> None:
        if isinstance(msg, m.ConfigGet):
            self.send(m.ConfigValue(seq, msg.param, msg.index, int(self.hz)))
        else:  # HELLO, PING
            super().handle(msg, seq)

    def tick(self, now: float) -> None:
        if now >= self.next_t:
            self.count += 1
            joints = (self.count % 20000,) + (5000,) * 11
            self.send(m.Sliders(self.mcu_us(), (512,) * 12, joints, 0))
            self.next_t += 1.0 / self.hz


@pytest.fixture
def camera() -> Iterator[FakeCamera]:
    cam = FakeCamera("wrist", 30.0)
    yield cam
    cam.close()


@pytest.fixture
def telehand() -> Iterator[Device]:
    board = FakeTeleHand(100.0)
    board.start()
    with Device(board.port, timeout=0.5) as dev:
        yield dev
    board.close()


@pytest.fixture
def deltahand() -> Iterator[Device]:
    with VirtualDeltaHand(mode="realtime") as hand, Device(hand.host, timeout=1.0) as dev:
        dev.sync_clock(8)
        yield dev


# ---- records and files ------------------------------------------------------------


def test_stream_rows_pack_and_load_the_same_values() -> None:
    for spec in (JOINT_STATE, SLIDERS, ACTIONS):
        assert spec.struct.size == spec.dtype.itemsize
    row = JOINT_STATE.struct.pack(
        12.5, 4_000_000_000, 12.25, 65535, *range(12), *range(-12, 0), *range(100, 112), 2, 513
    )
    got = np.frombuffer(row, JOINT_STATE.dtype)[0]
    assert got["host_time"] == 12.5 and got["mcu_time_us"] == 4_000_000_000 and got["seq"] == 65535
    assert list(got["target_um"]) == list(range(-12, 0)) and got["mode"] == 2 and got["fault_flags"] == 513


def _rows(n: int) -> list[bytes]:
    return [ACTIONS.struct.pack(float(i), *([float(i)] * 12)) for i in range(n)]


def test_a_torn_tail_is_dropped_wherever_the_cut_falls(tmp_path: Path) -> None:
    path = tmp_path / "actions.rec"
    rf = RecordFile(path)
    for row in _rows(5):
        rf.append(row)
    rf.close()
    whole = path.read_bytes()
    full = scan(whole)
    assert len(full.spans) == 5 and not full.torn
    last_start = full.spans[-1][0] - 10  # the last record's header
    for cut in range(last_start, len(whole)):
        part = scan(whole[:cut])
        assert len(part.spans) == 4, cut
        assert part.valid_bytes == last_start and part.torn_bytes == cut - last_start
    flipped = bytearray(whole)
    flipped[-3] ^= 0x40  # one bit in the last payload
    assert len(scan(bytes(flipped)).spans) == 4 and "CRC" in scan(bytes(flipped)).reason
    garbage = scan(whole + b"\x1d\x7e\xff\xff\xff\x7f")
    assert len(garbage.spans) == 5 and garbage.torn_bytes == 6
    assert scan(FILE_MAGIC[:5]).spans == []  # killed while writing the file header


def test_load_stream_keeps_every_intact_row(tmp_path: Path) -> None:
    path = tmp_path / "actions.rec"
    rf = RecordFile(path)
    for row in _rows(100):
        rf.append(row)
    rf.close()
    with open(path, "r+b") as f:
        f.truncate(path.stat().st_size - 7)
    rows, torn = load_stream(path, ACTIONS)
    assert list(rows["host_time"]) == [float(i) for i in range(99)]
    assert torn.bytes == ACTIONS.dtype.itemsize + 10 - 7 and torn.reason == "truncated record"


def test_the_writer_flushes_without_being_closed(tmp_path: Path) -> None:
    writer = EpisodeWriter(tmp_path, WriterConfig(flush_interval_s=0.1))
    writer.add_stream(ACTIONS)
    writer.start()
    for row in _rows(50):
        assert writer.put_row("actions", row)
    time.sleep(0.35)
    rows, _ = load_stream(tmp_path / "actions.rec", ACTIONS)  # read while the writer still runs
    assert len(rows) == 50
    writer.close()
    assert writer.error is None


def test_a_full_frame_queue_drops_without_blocking_the_camera(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def slow_encode(image: npt.NDArray[np.uint8], quality: int) -> bytes:
        time.sleep(0.2)  # a JPEG encoder far slower than the camera
        return encode_jpeg(image, quality)

    monkeypatch.setattr(writer_module, "encode_jpeg", slow_encode)
    writer = EpisodeWriter(tmp_path, WriterConfig(frame_queue_size=2))
    stream = writer.add_camera("slow")
    writer.start()
    worst = 0.0
    accepted = 0
    for i in range(20):
        t = time.perf_counter()
        accepted += writer.put_frame(stream, Frame(stripes(i, 480, 640), i, time.monotonic()), time.monotonic())
        worst = max(worst, time.perf_counter() - t)
    writer.close()
    assert writer.dropped[stream] > 0 and accepted + writer.dropped[stream] == 20
    assert writer.records()[stream] == accepted
    assert worst < 0.1, f"a frame callback took {worst * 1e3:.0f} ms: it waited for the encoder"


# ---- rates --------------------------------------------------------------------------


def test_rates_flag_a_slow_stream_as_aloha_does() -> None:
    rng = np.random.default_rng(0)
    fine = np.cumsum(rng.uniform(0.019, 0.021, 150))  # 50 Hz for 3 s
    slow = np.arange(0, 3, 1 / 40)
    report = check_rates({"fine": fine, "slow": slow}, {"fine": 50, "slow": 50}, 0.0, 3.0, min_fraction=42 / 50)
    assert report.streams["fine"].ok and abs(report.streams["fine"].mean_hz - 50) < 1
    assert not report.streams["slow"].ok and abs((report.streams["slow"].fraction or 0) - 0.8) < 0.01
    assert not report.ok and len(report.warnings) == 1 and report.warnings[0].startswith("slow: 40.0 Hz of 50 Hz")
    dead = stream_rate("cam", np.arange(0, 1.5, 1 / 30), 0.0, 3.0, 30, min_fraction=0.84)
    assert not dead.ok and dead.max_gap_s == pytest.approx(1.5 + 1 / 30, abs=1e-6)
    gappy = stream_rate("cam", [0.0, 0.1, 0.2, 0.9], 0.0, 1.0, 10, indices=[0, 1, 2, 9])
    assert gappy.gaps == 1 and gappy.source_drops == 6


# ---- keys ---------------------------------------------------------------------------


def test_keys_parse_arrows_letters_and_a_lone_escape() -> None:
    k = EpisodeKey
    assert parse_keys(b"\x1b[C\x1b[Dndrq") == [k.NEXT, k.RERECORD, k.NEXT, k.DISCARD, k.RERECORD, k.STOP]
    assert parse_keys(b"\x1b") == [k.STOP]
    assert parse_keys(b"\x1bOC\x1b[A x") == [k.NEXT]  # up arrow and other keys are ignored


def test_terminal_keys_read_a_real_terminal_in_cbreak_mode() -> None:
    master, slave = os.openpty()
    try:
        with TerminalKeys(slave) as keys:
            os.write(master, b"\x1b[C")
            os.write(master, b"d")
            got: list[EpisodeKey] = []
            deadline = time.monotonic() + 2
            while len(got) < 2 and time.monotonic() < deadline:
                key = keys.poll()
                if key is not None:
                    got.append(key)
                time.sleep(0.01)
        assert got == [EpisodeKey.NEXT, EpisodeKey.DISCARD]
    finally:
        os.close(master)
        os.close(slave)
    r, w = os.pipe()
    try:
        with pytest.raises(RuntimeError, match="need a terminal"), TerminalKeys(r):
            pass
    finally:
        os.close(r)
        os.close(w)


# ---- sessions -----------------------------------------------------------------------


class Script:
    """Presses keys from the status callback: `plan[attempt]` is (elapsed_s, key) for
    each recording attempt; `reset_keys` are pressed at the start of each reset."""

    def __init__(
        self, keys: QueueKeys, plan: list[tuple[float, EpisodeKey] | None], reset_keys: list[EpisodeKey | None]
    ) -> None:
        self.keys, self.plan, self.reset_keys = keys, plan, reset_keys
        self.events: list[SessionStatus] = []
        self.attempt = -1
        self.resets = -1
        self.pressed = False

    def __call__(self, s: SessionStatus) -> None:
        self.events.append(s)
        if s.event == "started":
            self.attempt += 1
            self.pressed = False
        elif s.event == "reset":
            self.resets += 1
            key = self.reset_keys[self.resets] if self.resets < len(self.reset_keys) else None
            if key is not None:
                self.keys.press(key)
        elif s.event == "tick" and s.phase == "recording" and not self.pressed:
            step = self.plan[self.attempt] if self.attempt < len(self.plan) else None
            if step is not None and s.elapsed_s >= step[0]:
                self.keys.press(step[1])
                self.pressed = True


def test_episode_keys_record_rerecord_discard_and_stop(
    tmp_path: Path, deltahand: Device, telehand: Device, camera: FakeCamera
) -> None:
    keys = QueueKeys()
    k = EpisodeKey
    # attempt 0: re-record; 1: time limit, saved, then thrown away in the reset; 2: saved by NEXT,
    # the reset ended by NEXT; 3 (episode 1): STOP saves it and ends the session
    script = Script(keys, [(0.3, k.RERECORD), None, (0.3, k.NEXT), (0.3, k.STOP)], [None, k.DISCARD, k.NEXT])
    config = SessionConfig(
        tmp_path / "rec",
        "pick up the cube",
        num_episodes=3,
        episode_time_s=0.7,
        reset_time_s=0.3,
        rig={"camera": "wrist"},
        calibration={"offsets": [1, 2]},
        status_interval_s=0.02,
    )
    session = RecordingSession(
        config, deltahand=deltahand, telehand=telehand, cameras=[camera], keys=keys, on_status=script
    )
    stop = threading.Event()

    def relay() -> None:  # what the twin relay does: log each target it sends
        while not stop.is_set():
            session.log_action(np.full(12, 7000.5))
            time.sleep(0.01)

    threading.Thread(target=relay, daemon=True).start()
    try:
        result = session.run()
    finally:
        stop.set()
    assert not session.log_action([0.0] * 12)  # nothing is kept outside an episode
    events = [s.event for s in script.events if s.event != "tick"]
    assert events.count("started") == 4 and events.count("saved") == 3 and events.count("discarded") == 2
    assert events[-1] == "stopped" and result.stopped_by == "stop"
    root = config.root
    assert [p.name for p in list_episodes(root)] == ["episode_000000", "episode_000001"]
    assert result.saved == list_episodes(root)
    thrown = sorted((root / DISCARDED_DIR).iterdir())
    assert [p.name for p in thrown] == ["episode_000000-0", "episode_000000-1"]
    reasons = {json.loads((p / "meta.json").read_text())["discarded"] for p in thrown}
    assert reasons == {"re-record", "thrown away during the reset"}
    for path, reason in zip(list_episodes(root), ["key next", "key stop"], strict=True):
        with load_episode(path) as ep:
            assert ep.complete and ep.meta["end_reason"] == reason and ep.task == "pick up the cube"
            assert ep.meta["rig"] == {"camera": "wrist"} and ep.meta["calibration"] == {"offsets": [1, 2]}
            dh = ep.meta["boards"]["deltahand"]
            assert dh["board_kind"] == "VIRTUAL_DELTAHAND" and dh["schema_hash"] == f"0x{m.SCHEMA_HASH:08X}"
            assert dh["firmware"].count(".") == 2 and ep.meta["boards"]["telehand"]["board_kind"] == "TELEHAND"
            assert ep.meta["target_rates"]["joint_state"] == 250 and ep.meta["target_rates"]["cam_wrist"] == 30
            js, sl, acts = ep.stream(JOINT_STATE), ep.stream(SLIDERS), ep.actions
            assert min(len(js), len(sl), len(acts), len(ep.cameras["wrist"])) > 3
            assert np.all(np.diff(js["host_time"]) >= 0) and not np.isnan(js["mcu_host_time"]).any()
            assert np.all(np.diff(sl["joint_um"][:, 0]) == 1)  # every TeleHand frame, in order
            assert np.all(acts["target_um"] == np.float32(7000.5))
            cam = ep.cameras["wrist"]
            assert all(read_stripes(cam.image(i)) == cam.index[i] % 256 for i in range(len(cam)))
            rates = ep.meta["rates"]["streams"]
            assert rates["joint_state"]["samples"] == len(js) == ep.meta["samples"]["joint_state"]
            assert rates["cam_wrist"]["target_hz"] == 30 and rates["actions"]["target_hz"] is None
            assert not any(t.bytes for t in ep.torn.values())


def _short(
    root: Path,
    task: str = "wave",
    *,
    resume: bool = False,
    target_rates: dict[str, float] | None = None,
    discard_low_rate: bool = False,
) -> SessionConfig:
    return SessionConfig(
        root,
        task,
        num_episodes=1,
        episode_time_s=0.3,
        reset_time_s=0.0,
        resume=resume,
        target_rates=target_rates or {},
        discard_low_rate=discard_low_rate,
    )


def test_resume_continues_numbering_and_refuses_what_differs(tmp_path: Path, telehand: Device) -> None:
    root = tmp_path / "rec"
    RecordingSession(_short(root), telehand=telehand).run()
    with pytest.raises(FileExistsError, match="resume"):
        RecordingSession(_short(root), telehand=telehand).run()
    again = RecordingSession(_short(root, resume=True), telehand=telehand).run()
    assert [p.name for p in again.saved] == ["episode_000001"]
    with pytest.raises(ResumeMismatchError, match="task is 'wave' here, the session's is 'push'"):
        RecordingSession(_short(root, "push", resume=True), telehand=telehand).run()
    cam = FakeCamera("top")
    try:
        with pytest.raises(ResumeMismatchError, match="cameras are"):
            RecordingSession(_short(root, resume=True), telehand=telehand, cameras=[cam]).run()
    finally:
        cam.close()
    manifest = json.loads((root / DATASET_FILE).read_text())
    manifest["boards"]["telehand"]["schema_hash"] = "0x12345678"  # recorded with another firmware schema
    (root / DATASET_FILE).write_text(json.dumps(manifest))
    with pytest.raises(ResumeMismatchError, match="telehand schema_hash is 0x12345678 here"):
        RecordingSession(_short(root, resume=True), telehand=telehand).run()
    assert len(list_episodes(root)) == 2


def test_a_slow_stream_warns_or_discards_the_episode(tmp_path: Path, telehand: Device) -> None:
    events: list[SessionStatus] = []
    slow = {"sliders": 1000.0}  # the fake TeleHand streams 100 Hz
    warned = RecordingSession(_short(tmp_path / "a", target_rates=slow), telehand=telehand, on_status=events.append)
    warned.run()
    assert any(s.event == "warning" and "below 84% of target" in s.message for s in events)
    with load_episode(list_episodes(tmp_path / "a")[0]) as ep:
        assert ep.complete and ep.meta["rate_ok"] is False
        assert ep.meta["rates"]["streams"]["sliders"]["fraction"] < 0.2
    keys = QueueKeys()

    def stop_after_a_discard(s: SessionStatus) -> None:  # else it records again until the rate is met
        if s.event == "discarded":
            keys.press(EpisodeKey.STOP)

    config = _short(tmp_path / "b", target_rates=slow, discard_low_rate=True)
    result = RecordingSession(config, telehand=telehand, keys=keys, on_status=stop_after_a_discard).run()
    assert result.saved == [] and list_episodes(tmp_path / "b") == [] and len(result.discarded) == 2
    meta = json.loads((result.discarded[0] / "meta.json").read_text())
    assert meta["discarded"] == "rate below minimum" and meta["rate_ok"] is False


def test_records_the_sdks_own_camera(tmp_path: Path, telehand: Device) -> None:
    from tilde_sdk.camera import SyntheticCamera  # the real Camera class, with a rendered source

    with SyntheticCamera(lambda t: stripes(round(t * 30)), name="in_hand", fps=30.0) as cam:
        cam.wait_first(5.0)
        result = RecordingSession(_short(tmp_path / "rec"), telehand=telehand, cameras=[cam]).run()
    with load_episode(result.saved[0]) as ep:
        frames = ep.cameras["in_hand"]
        assert len(frames) > 3 and ep.meta["cameras"]["in_hand"]["target_fps"] == 30.0
        assert np.all(np.diff(frames.index) > 0) and np.all(np.diff(frames.capture_time) > 0)
        assert all(read_stripes(frames.image(i)) == frames.index[i] % 256 for i in range(len(frames)))
