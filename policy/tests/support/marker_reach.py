"""Marker reach: bring finger 0's fingertip to a marker that only the camera shows.

The scene holds one marker, a point in the hand frame (mm) at the depth of finger 0's rest
fingertip, drawn at a random XY in an annulus of ``MARKER_RADIUS_MM`` around it. The camera looks up
at finger 0's workspace (a view of ``VIEW_SIZE`` px at ``VIEW_MM_PER_PX``, centred on finger 0's
centre): the fingertips come from ``render_fingertips`` (FK of the measured joints) and the marker is
a cyan ring with a dot on top. The expert moves finger 0's three joints on a min-jerk path from the
rest pose to IK(marker) at ``EXPERT_HZ``, the other fingers held at rest. Success is the 3-D distance
from finger 0's fingertip (FK of the measured joints) to the marker within ``TOLERANCE_MM``.
Every episode starts from the same rest pose, so the joint state alone says nothing about the marker.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from tilde_sdk.camera import Camera, SyntheticCamera
from tilde_sdk.clients.deltahand import DeltaHand
from tilde_sdk.hand.kinematics import HandKinematics
from tilde_sdk.protocol import messages as m
from tilde_sdk.recorder import RecordingSession, SessionConfig, SessionResult, SessionStatus
from tilde_sdk.sim.hand_camera import render_fingertips

F64 = npt.NDArray[np.float64]
Image = npt.NDArray[np.uint8]

FINGER = 0
N_JOINTS = 12
REST_MM = 7.0  # every joint at rest; finger 0's tip is then at z = -48 mm, mid-way in its 20 mm stroke
MARKER_RADIUS_MM = (4.0, 14.0)  # annulus around the rest tip (XY); reachable with travels of 6..13 mm
# 4 mm is about 1.3 mm of joint travel (a tower moves the tip ~3 mm per mm) and under the 5.3 mm
# radius of the drawn fingertip; the nearest marker is 4 mm away, so staying at rest never succeeds.
TOLERANCE_MM = 4.0
VIEW_SIZE = (96, 128)  # (h, w) px of the rendered frame: 38.4 x 51.2 mm around finger 0's centre
VIEW_MM_PER_PX = 0.4
MARKER_COLOUR = (40, 230, 230)  # RGB cyan: no fingertip has it
MARKER_RING_PX = 16  # ring radius; finger 0's disc at the marker depth has radius 13 px
EXPERT_HZ = 50.0
MOVE_S = 0.7  # the expert's rest -> marker move (peak joint speed under 18 mm/s; the plant does 28)
HOLD_S = 0.4  # then it holds the goal until the episode ends
RESET_MOVE_S = 0.4  # back to rest between episodes
SETTLE_S = 0.2
TASK = "marker reach: finger 0 to the marker the camera shows"

OnSend = Callable[[tuple[int, ...]], object]


def rest_joints() -> F64:
    """The rest pose (12,) mm: every joint at REST_MM."""
    return np.full(N_JOINTS, REST_MM)


def min_jerk(s: float) -> float:
    """The min-jerk profile 10s³ - 15s⁴ + 6s⁵ of s clipped to [0, 1]."""
    s = min(1.0, max(0.0, s))
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


@dataclass
class MarkerScene:
    """The current marker (3,) mm in the hand frame; `sample` draws a new one. Read by the camera thread."""

    kinematics: HandKinematics = field(default_factory=HandKinematics)
    marker: F64 = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        self.rest_tip: F64 = self.kinematics.fk(rest_joints())[FINGER].copy()
        self.marker = self.rest_tip.copy()

    def sample(self, rng: np.random.Generator) -> F64:
        """A marker uniform (by area) in the annulus MARKER_RADIUS_MM around the rest tip, at its depth."""
        lo, hi = MARKER_RADIUS_MM
        r = math.sqrt(rng.uniform(lo * lo, hi * hi))
        a = rng.uniform(0.0, 2.0 * math.pi)
        marker: F64 = self.rest_tip + np.array([r * math.cos(a), r * math.sin(a), 0.0])
        self.set(marker)
        return marker

    def set(self, marker: npt.ArrayLike) -> None:
        self.marker = np.asarray(marker, dtype=np.float64).reshape(3).copy()  # one assignment: thread-safe


def render_scene(
    tips_mm: F64,
    marker_mm: F64,
    kinematics: HandKinematics,
    size: tuple[int, int] = VIEW_SIZE,
    mm_per_px: float = VIEW_MM_PER_PX,
) -> Image:
    """RGB (h, w, 3): the fingertips (4, 3) and the marker seen from below finger 0's centre."""
    centre = np.array([*kinematics.centres[FINGER][:2], 0.0])
    img = render_fingertips(tips_mm - centre, size, mm_per_px)
    h, w = size
    u = round(float(w / 2 + (marker_mm[0] - centre[0]) / mm_per_px))
    v = round(float(h / 2 - (marker_mm[1] - centre[1]) / mm_per_px))
    ring = max(2, round(MARKER_RING_PX * 0.4 / mm_per_px))
    cv2.circle(img, (u, v), ring, MARKER_COLOUR, max(1, ring // 5), lineType=cv2.LINE_AA)
    cv2.circle(img, (u, v), max(1, ring // 5), MARKER_COLOUR, -1, lineType=cv2.LINE_AA)
    return img


def marker_camera(
    hand: DeltaHand, scene: MarkerScene, *, fps: float = 30.0, size: tuple[int, int] = VIEW_SIZE
) -> SyntheticCamera:
    """The task's camera ("in_hand"): `hand`'s latest measured fingertips and `scene`'s marker at `fps`."""
    kin = hand.kinematics

    def render(_t: float) -> Image:
        st = hand.latest(m.JointState)
        joints = np.asarray(st.position_um if st is not None else rest_joints() * 1000.0, dtype=np.float64) / 1000.0
        return render_scene(kin.fk(joints), scene.marker, kin, size)

    return SyntheticCamera(render, name="in_hand", fps=fps)


def expert_goal(kinematics: HandKinematics, marker_mm: npt.ArrayLike) -> F64:
    """Joint targets (12,): finger 0 at IK(marker), the others at rest. UnreachableError off the workspace."""
    tips = kinematics.fk(rest_joints())
    tips[FINGER] = np.asarray(marker_mm, dtype=np.float64)
    goal: F64 = kinematics.ik(tips)
    return goal


def drive(
    hand: DeltaHand,
    start: npt.ArrayLike,
    goal: npt.ArrayLike,
    move_s: float,
    *,
    hold_s: float = 0.0,
    rate_hz: float = EXPERT_HZ,
    on_send: OnSend | None = None,
) -> None:
    """Min-jerk from `start` to `goal` (12,) mm over `move_s`, then `goal` for `hold_s`; a target every 1/rate_hz s."""
    a, b = np.asarray(start, dtype=np.float64), np.asarray(goal, dtype=np.float64)
    period = 1.0 / rate_hz
    t0 = time.monotonic()
    k = 0
    while (t := k * period) <= move_s + hold_s + 1e-9:
        delay = t0 + t - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        um = hand.set_targets(a + (b - a) * min_jerk(t / move_s if move_s > 0 else 1.0), clip=True)
        if on_send is not None:
            on_send(um)
        k += 1


def reset_hand(hand: DeltaHand, move_s: float = RESET_MOVE_S, settle_s: float = SETTLE_S) -> None:
    """Back to the rest pose from wherever the hand is (its measured joints), then wait `settle_s`."""
    drive(hand, hand.positions_mm(), rest_joints(), move_s)
    time.sleep(settle_s)


def fingertip_error(hand: DeltaHand, marker_mm: npt.ArrayLike) -> float:
    """3-D distance (mm) from finger 0's fingertip, by FK of the measured joints, to the marker."""
    return float(np.linalg.norm(hand.fingertips()[FINGER] - np.asarray(marker_mm, dtype=np.float64)))


def success(hand: DeltaHand, marker_mm: npt.ArrayLike, tol_mm: float = TOLERANCE_MM) -> bool:
    """Finger 0's measured fingertip within `tol_mm` (3-D) of the marker."""
    return fingertip_error(hand, marker_mm) <= tol_mm


@dataclass(frozen=True)
class ReachOutcome:
    """One evaluated episode."""

    marker_mm: tuple[float, float, float]
    error_mm: float
    success: bool
    stop_reason: str = ""


class _Expert:
    """A 50 Hz sender thread following the current plan; every target sent goes to `on_send`."""

    def __init__(self, hand: DeltaHand, on_send: OnSend, rate_hz: float = EXPERT_HZ) -> None:
        self.hand, self.on_send, self.period = hand, on_send, 1.0 / rate_hz
        self._plan: tuple[F64, F64, float, float] = (rest_joints(), rest_joints(), time.monotonic(), 0.0)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="marker-expert", daemon=True)
        self.error: BaseException | None = None

    def plan(self, start: F64, goal: F64, move_s: float) -> None:
        self._plan = (start, goal, time.monotonic(), move_s)

    def current(self) -> F64:
        a, b, t0, dur = self._plan
        s = min_jerk((time.monotonic() - t0) / dur) if dur > 0 else 1.0
        out: F64 = a + (b - a) * s
        return out

    def __enter__(self) -> _Expert:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(2.0)

    def _run(self) -> None:
        next_t = time.monotonic()
        try:
            while not self._stop.is_set():
                self.on_send(self.hand.set_targets(self.current(), clip=True))
                next_t += self.period
                self._stop.wait(max(0.0, next_t - time.monotonic()))
        except BaseException as exc:  # reported by record_demos
            self.error = exc


def record_demos(
    hand: DeltaHand,
    camera: Camera,
    scene: MarkerScene,
    root: Path,
    n_episodes: int,
    rng: np.random.Generator,
    *,
    move_s: float = MOVE_S,
    hold_s: float = HOLD_S,
    reset_s: float = RESET_MOVE_S + SETTLE_S,
) -> tuple[SessionResult, list[F64]]:
    """Records `n_episodes` expert demos into `root` through a RecordingSession (the sent targets logged
    as actions); between episodes the expert returns to rest and the scene gets its next marker.
    Returns the session's result and each episode's marker. The hand must be in POSITION mode at rest."""
    markers: list[F64] = [scene.sample(rng)]
    cfg = SessionConfig(
        root=Path(root),
        task=TASK,
        num_episodes=n_episodes,
        episode_time_s=move_s + hold_s,
        reset_time_s=reset_s,
        rig={"rig": "virtual", "expert": f"min-jerk {move_s:g} s at {EXPERT_HZ:g} Hz", "finger": FINGER},
    )
    session: RecordingSession | None = None

    def log(um: Sequence[int]) -> None:
        if session is not None:
            session.log_action(um)

    with _Expert(hand, log) as expert:

        def on_status(s: SessionStatus) -> None:
            if s.event == "started":
                expert.plan(rest_joints(), expert_goal(hand.kinematics, markers[-1]), move_s)
            elif s.event == "reset":
                markers.append(scene.sample(rng))
                expert.plan(expert.current(), rest_joints(), min(RESET_MOVE_S, reset_s))

        session = RecordingSession(cfg, deltahand=hand, cameras=[camera], on_status=on_status)
        result = session.run()
    if expert.error is not None:
        raise RuntimeError(f"the expert stopped: {expert.error}") from expert.error
    return result, markers[: len(result.saved)]
