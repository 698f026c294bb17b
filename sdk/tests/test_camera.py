"""Camera readers: real video files, a real MJPEG-over-HTTP stream, synthetic cameras, failures."""

from __future__ import annotations

import http.server
import itertools
import socketserver
import statistics
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest

from tilde_sdk.camera import Camera, CameraError, Frame, SyntheticCamera, open_camera, pattern
from tilde_sdk.camera.base import Image


def wait_until(pred: Callable[[], bool], timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.01)
    return pred()


def level_frame(level: int, size: tuple[int, int] = (48, 64)) -> Image:
    return np.full((*size, 3), level, dtype=np.uint8)


def index_render(size: tuple[int, int] = (24, 32), fps: float = 100.0) -> Callable[[float], Image]:
    """Frames whose first pixel holds the frame number (mod 256), so order can be read back."""

    def render(t: float) -> Image:
        img = np.zeros((*size, 3), dtype=np.uint8)
        img[0, 0, 0] = round(t * fps) % 256
        return img

    return render


@pytest.mark.parametrize(("suffix", "fourcc"), [("avi", "MJPG"), ("mp4", "mp4v")])
def test_video_file_plays_at_its_fps_in_order(tmp_path: Path, suffix: str, fourcc: str) -> None:
    path = tmp_path / f"clip.{suffix}"
    n, fps = 40, 50.0
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*fourcc), fps, (64, 48))
    assert writer.isOpened(), f"no {fourcc} writer in this OpenCV build"
    for k in range(n):
        writer.write(level_frame(10 + 5 * k))
    writer.release()

    cam = open_camera(str(path))
    assert (cam.name, cam.target_fps) == ("clip", fps)  # the file's own rate
    frames: list[Frame] = []
    cam.subscribe(frames.append)
    with cam:
        first = cam.wait_first(5.0)
        assert wait_until(lambda: cam.stats().state == "ended", 5.0)
    st = cam.stats()
    # Real-time playback: a starved reader skips frames (none on an idle machine), and counts them.
    assert (st.frames + st.dropped, st.connected, st.error) == (n, False, None) and st.dropped <= n // 2
    index = [f.index for f in frames]
    assert frames[0] is first and index[0] == 0 and index[-1] == n - 1
    assert all(b > a for a, b in itertools.pairwise(index))
    # Content in order: each frame shows its own level (codecs shift it a little).
    levels = [float(f.image.mean()) for f in frames]
    np.testing.assert_allclose(levels, [10 + 5 * k for k in index], atol=4.0)
    assert frames[0].image.shape == (48, 64, 3) and frames[0].image.dtype == np.uint8
    assert not frames[0].image.flags.writeable
    times = [f.capture_time for f in frames]
    assert all(b > a for a, b in itertools.pairwise(times))
    measured = (index[-1] - index[0]) / (times[-1] - times[0])
    assert measured == pytest.approx(fps, rel=0.1)


def test_video_file_loops_with_a_continuing_index(tmp_path: Path) -> None:
    path = tmp_path / "short.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), 100.0, (64, 48))
    for k in range(5):
        writer.write(level_frame(40 * k + 20))
    writer.release()
    frames: list[Frame] = []
    cam = open_camera(str(path), loop=True, size=(24, 32))
    cam.subscribe(frames.append)
    with cam:
        assert wait_until(lambda: len(frames) >= 12, 3.0)
        got = list(frames)
        st = cam.stats()
    index = [f.index for f in got]
    # Real-time playback may skip frames on a busy machine; they are counted, and the index
    # still runs on across the loop instead of restarting at 0.
    assert index[0] == 0 and index[-1] >= 11 and all(b > a for a, b in itertools.pairwise(index))
    assert st.dropped >= index[-1] + 1 - len(got)
    assert got[0].image.shape == (24, 32, 3)  # resized to (h, w)
    levels = [round((float(f.image.mean()) - 20) / 40) for f in got]
    assert levels == [k % 5 for k in index]


def test_slow_subscriber_never_blocks_latest_and_drops_are_counted() -> None:
    fps, run_s = 200.0, 0.6
    cam = SyntheticCamera(index_render(fps=fps), name="slow", fps=fps)
    seen: list[Frame] = []

    def slow(frame: Frame) -> None:
        seen.append(frame)
        time.sleep(0.05)

    cam.subscribe(slow)
    calls: list[float] = []
    with cam:
        cam.wait_first(2.0)
        end = time.monotonic() + run_s
        while time.monotonic() < end:
            t0 = time.perf_counter()
            f = cam.latest()
            calls.append(time.perf_counter() - t0)
            assert f is not None
            time.sleep(0.0005)
        st = cam.stats()
    # A latest() that waited on the subscriber would take 50 ms; it takes microseconds.
    print(
        f"latest(): median {statistics.median(calls) * 1e6:.1f} us, max {max(calls) * 1e6:.0f} us, {len(calls)} calls"
    )
    # One that waited would be slow on every frame the subscriber takes (~12); a host pause may
    # land in one or two calls.
    assert sorted(calls)[-3] < 0.04 and statistics.median(calls) < 1e-4
    assert 3 <= st.frames <= 16 and st.fps < 26.0  # the subscriber's pace (20 fps) bounds it
    assert st.dropped > 0.7 * run_s * fps  # the frames rendered late were skipped, and counted
    indices = [f.index for f in seen]
    assert sum(b - a - 1 for a, b in itertools.pairwise(indices)) <= st.dropped
    assert all(int(f.image[0, 0, 0]) == f.index % 256 for f in seen)  # index is the source counter


def test_frames_no_poller_took_are_counted_as_unread() -> None:
    cam = SyntheticCamera(index_render(), name="polled", fps=100.0)
    with cam:
        cam.wait_first(2.0)
        assert cam.stats().unread == 0
        polls = 0
        for _ in range(10):
            assert cam.latest() is not None
            polls += 1
            time.sleep(0.03)
        st = cam.stats()
    assert st.frames > 10 and st.frames + st.dropped > 20  # a host pause costs frames, counted as dropped
    assert st.unread >= st.frames - polls - 3  # ~3 frames per poll went by untaken


def test_dead_source_is_reported() -> None:
    def render(t: float) -> Image:
        if t >= 0.05:
            raise RuntimeError("sensor unplugged")
        return level_frame(1)

    cam = SyntheticCamera(render, name="dead", fps=100.0)
    with cam:
        cam.wait_first(2.0)
        assert wait_until(lambda: cam.stats().state == "failed", 2.0)
        st = cam.stats()
        # Frames 0-4 are good. A reader a frame late on a busy host skips ahead (a skip into
        # the dead time is never published), so fewer may arrive, never more.
        assert not st.connected and 1 <= st.frames <= 5 and st.frames + st.dropped <= 5
        assert st.error is not None and "RuntimeError: sensor unplugged" in st.error
        last = cam.latest()  # the last good frame stays readable, its age tells
        assert last is not None and last.index <= 4

    def broken(t: float) -> Image:
        raise RuntimeError("no sensor")

    with pytest.raises(CameraError, match=r"camera dead: no frame within 2 s \(failed: .*RuntimeError: no sensor"):
        SyntheticCamera(broken, name="dead", fps=100.0).start().wait_first(2.0)


def test_stalled_source_is_detected_and_recovers() -> None:
    go = threading.Event()
    go.set()

    def render(t: float) -> Image:
        go.wait()
        return level_frame(2)

    cam = SyntheticCamera(render, name="stall", fps=50.0, stall_timeout_s=0.15)
    with cam:
        cam.wait_first(2.0)
        assert cam.stats().connected
        go.clear()
        assert wait_until(lambda: cam.stats().state == "stalled", 1.0)
        st = cam.stats()
        assert not st.connected and st.age_s is not None and st.age_s > 0.15
        t0 = time.perf_counter()
        assert cam.latest() is not None
        assert time.perf_counter() - t0 < 0.04  # does not wait for the stalled source
        go.set()
        assert wait_until(lambda: cam.stats().connected, 1.0)


class _MjpegHandler(http.server.BaseHTTPRequestHandler):
    """What ustreamer or mjpg-streamer serve: multipart/x-mixed-replace JPEGs."""

    server: _MjpegServer

    def log_message(self, format: str, *args: object) -> None:
        pass

    def do_GET(self) -> None:
        self.send_response(200)
        self.send_header("Content-Type", "multipart/x-mixed-replace; boundary=frame")
        self.end_headers()
        k = 0
        try:
            while not self.server.halt.is_set():
                _, jpg = cv2.imencode(".jpg", level_frame((k * 7) % 256))
                head = b"--frame\r\nContent-Type: image/jpeg\r\nContent-Length: %d\r\n\r\n" % len(jpg)
                self.wfile.write(head + jpg.tobytes() + b"\r\n")
                k += 1
                time.sleep(0.02)
        except (BrokenPipeError, ConnectionResetError):
            pass


class _MjpegServer(socketserver.ThreadingMixIn, http.server.HTTPServer):
    daemon_threads = True
    allow_reuse_address = True
    halt: threading.Event


@pytest.fixture
def mjpeg_server() -> Iterator[Callable[[int], _MjpegServer]]:
    servers: list[_MjpegServer] = []

    def serve(port: int = 0) -> _MjpegServer:
        srv = _MjpegServer(("127.0.0.1", port), _MjpegHandler)
        srv.halt = threading.Event()
        threading.Thread(target=srv.serve_forever, daemon=True).start()
        servers.append(srv)
        return srv

    yield serve
    for srv in servers:
        srv.halt.set()
        srv.shutdown()
        srv.server_close()


def test_mjpeg_http_stream_reads_and_reconnects(mjpeg_server: Callable[[int], _MjpegServer]) -> None:
    srv = mjpeg_server(0)
    port = srv.server_address[1]
    cam = open_camera(f"http://127.0.0.1:{port}/stream", fps=50.0, size=(24, 32))
    assert cam.name == f"127.0.0.1:{port}"
    with cam:
        first = cam.wait_first(5.0)
        assert first.image.shape == (24, 32, 3)
        assert wait_until(lambda: cam.stats().frames >= 10, 3.0)
        srv.halt.set()  # the streamer dies
        srv.shutdown()
        srv.server_close()
        assert wait_until(lambda: cam.stats().state == "reconnecting", 3.0)
        assert not cam.stats().connected
        before = cam.stats().frames
        mjpeg_server(port)  # and comes back
        assert wait_until(lambda: cam.stats().connected and cam.stats().frames > before + 5, 5.0)
        st = cam.stats()
    assert st.reconnects >= 1 and st.error is not None  # the outage stays on record


def test_unreachable_url_is_reported_while_retrying() -> None:
    with socketserver.TCPServer(("127.0.0.1", 0), socketserver.BaseRequestHandler) as s:
        port = s.server_address[1]  # a port that was free a moment ago, now closed again
    cam = open_camera(f"rtsp://user:secret@127.0.0.1:{port}/cam", name="in_hand")
    with cam, pytest.raises(CameraError) as exc:
        cam.wait_first(0.6)
    msg = str(exc.value)
    assert "camera in_hand: no frame within 0.6 s (reconnecting: cannot open url rtsp://user:***@127.0.0.1" in msg
    assert "secret" not in msg and cam.stats().reconnects >= 1


def test_open_camera_specs(tmp_path: Path) -> None:
    with pytest.raises(CameraError, match="no such video file"):
        open_camera(str(tmp_path / "missing.mp4"))
    with pytest.raises(ValueError, match="unsupported camera URL scheme 'ftp'"):
        open_camera("ftp://host/x")
    with pytest.raises(ValueError, match="unknown synthetic pattern 'plaid'"):
        open_camera("synthetic:plaid")
    with pytest.raises(ValueError, match="fps must be > 0"):
        open_camera("synthetic", fps=0)
    cam = open_camera("synthetic:checker", fps=60, size=(30, 40))
    assert isinstance(cam, Camera) and (cam.name, cam.target_fps) == ("synthetic-checker", 60.0)
    with cam:
        assert cam.wait_first(2.0).image.shape == (30, 40, 3)
    for kind in ("bars", "checker", "noise"):
        a, b = pattern(kind, (16, 24))(0.0), pattern(kind, (16, 24))(0.5)
        assert a.shape == (16, 24, 3) and a.dtype == np.uint8 and not np.array_equal(a, b)
