"""The rig's streams as Rerun entities: columns of samples in, `send_columns` out.

Entities (one definition, used by the live view and by `view_episode` alike):

    deltahand/joint/JJ/position   JOINT_STATE measured position, mm (JJ = 00..11, finger JJ // 3)
    deltahand/joint/JJ/target     JOINT_STATE target (after the board's limits and slew), mm
    deltahand/joint/JJ/action     the host's targets (relay, policy, replay), mm
    telehand/joint/JJ/slider      SLIDERS calibrated value for DeltaHand joint JJ, mm
    deltahand/fingertips          FK of the measured joints: 4 points (finger 0..3), mm, hand frame
    telehand/fingertips           FK of the sliders (the TeleHand is the hand's kinematic twin)
    deltahand/faults              a text entry per fault latched (ERROR; "already latched" at the first
                                  sample) or cleared (INFO)
    camera/NAME                   the camera's frames (JPEG)

Timelines: `host_time`, on every entity, is the host's receive time (time.monotonic() when the
frame arrived, as the recorder stores it; camera frames: their capture time), in seconds from
`origin`. `deltahand_clock` and `telehand_clock` are each board's own clock (its uptime from the
messages' mcu_time_us), on that board's entities only. The board clocks are not mapped onto the
host's: a PING burst (`Device.sync_clock`) fits the drift too poorly for that (on the virtual
boards 16 PINGs gave rate errors of 2 % and more, tens of ms off within seconds).
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
import numpy.typing as npt
import rerun as rr
import rerun.blueprint as rrb

from ...clients.deltahand import FaultReport
from ...hand.kinematics import HandKinematics
from ...protocol import messages as m

F64 = npt.NDArray[np.float64]
N_JOINTS = m.N_JOINTS
N_FINGERS = 4
HOST_TIME = "host_time"
BOARDS = ("deltahand", "telehand")
FAULTS = "deltahand/faults"
FINGER_COLOURS = ((230, 25, 75), (60, 180, 75), (0, 130, 200), (245, 130, 48))
TIP_HZ = 30.0  # fingertips are drawn at most this often (FK of every 250 Hz sample buys nothing)


def clock_timeline(board: str) -> str:
    return f"{board}_clock"


def joint_path(board: str, joint: int, series: str) -> str:
    return f"{board}/joint/{joint:02d}/{series}"


def fingertips_path(board: str) -> str:
    return f"{board}/fingertips"


def camera_path(name: str) -> str:
    return f"camera/{name}"


def blueprint(cameras: Sequence[str] = ()) -> rrb.Blueprint:
    """One time series per finger (its three joints, every series), the fingertips in 3-D, the
    cameras and the faults."""
    fingers = [
        rrb.TimeSeriesView(
            name=f"finger {f}",
            origin="/",
            contents=[f"+ /{b}/joint/{j:02d}/**" for b in BOARDS for j in range(3 * f, 3 * f + 3)],
        )
        for f in range(N_FINGERS)
    ]
    side = [
        rrb.Spatial3DView(name="fingertips", origin="/", contents=[f"+ /{fingertips_path(b)}" for b in BOARDS]),
        *(rrb.Spatial2DView(name=c, origin=f"/{camera_path(c)}") for c in cameras),
        rrb.TextLogView(name="faults", origin=f"/{FAULTS}"),
    ]
    return rrb.Blueprint(rrb.Horizontal(rrb.Grid(*fingers), rrb.Vertical(*side), column_shares=[3, 2]))


class _Unwrap:
    """A board's u32 microsecond clock, unwrapped across calls, in seconds."""

    def __init__(self) -> None:
        self.last: int | None = None
        self.wraps = 0

    def __call__(self, mcu_us: npt.ArrayLike) -> F64:
        raw = np.asarray(mcu_us, dtype=np.int64)
        if raw.size == 0:
            return np.zeros(0)
        prev = np.concatenate([[raw[0] if self.last is None else self.last], raw[:-1]])
        wraps = self.wraps + np.cumsum(prev - raw > 1 << 31)
        self.last, self.wraps = int(raw[-1]), int(wraps[-1])
        return np.asarray((raw + wraps * (1 << 32)) * 1e-6, dtype=np.float64)


class ViewLogger:
    """Sends columns of the rig's samples to one Rerun recording. Called from one thread at a time;
    each call takes a batch (the live view's few ms, or a whole recorded stream)."""

    def __init__(
        self,
        rec: rr.RecordingStream,
        *,
        origin: float = 0.0,
        kinematics: HandKinematics | None = None,
        tip_hz: float = TIP_HZ,
    ) -> None:
        self.rec = rec
        self.origin = origin  # host monotonic s at host_time 0
        self.kinematics = kinematics if kinematics is not None else HandKinematics()
        self.tip_hz = tip_hz
        self._unwrap = {b: _Unwrap() for b in BOARDS}
        self._tip_bucket = dict.fromkeys(BOARDS, -(1 << 62))
        self._flags: int | None = None  # the last fault bits seen; None before the first sample
        self._fault_msgs: dict[int, m.Fault] = {}
        self._styled: set[str] = set()

    # ---- the streams ----------------------------------------------------------------------
    def joint_states(
        self,
        host_time: npt.ArrayLike,
        mcu_us: npt.ArrayLike,
        position_mm: npt.ArrayLike,
        target_mm: npt.ArrayLike,
        fault_flags: npt.ArrayLike,
    ) -> None:
        """JOINT_STATE rows: (N,) times, (N, 12) mm, (N,) fault bits."""
        t, clock = self._host(host_time), self._unwrap["deltahand"](mcu_us)
        if t.size == 0:
            return
        pos, tgt = _rows(position_mm, t.size), _rows(target_mm, t.size)
        idx = self._index(t, "deltahand", clock)
        for j in range(N_JOINTS):
            self._scalar(joint_path("deltahand", j, "position"), idx, pos[:, j])
            self._scalar(joint_path("deltahand", j, "target"), idx, tgt[:, j])
        self._tips("deltahand", t, clock, pos)
        self._faults(t, clock, np.asarray(fault_flags, dtype=np.int64))

    def sliders(self, host_time: npt.ArrayLike, mcu_us: npt.ArrayLike, joint_mm: npt.ArrayLike) -> None:
        """SLIDERS rows: (N,) times, (N, 12) calibrated values in DeltaHand joint order, mm."""
        t, clock = self._host(host_time), self._unwrap["telehand"](mcu_us)
        if t.size == 0:
            return
        v = _rows(joint_mm, t.size)
        idx = self._index(t, "telehand", clock)
        for j in range(N_JOINTS):
            self._scalar(joint_path("telehand", j, "slider"), idx, v[:, j])
        self._tips("telehand", t, clock, v)

    def actions(self, host_time: npt.ArrayLike, target_mm: npt.ArrayLike) -> None:
        """Targets the host sent (relay, policy, replay): (N,) host times, (N, 12) mm."""
        t = self._host(host_time)
        if t.size == 0:
            return
        v = _rows(target_mm, t.size)
        idx = self._index(t)
        for j in range(N_JOINTS):
            self._scalar(joint_path("deltahand", j, "action"), idx, v[:, j])

    def images(self, camera: str, host_time: npt.ArrayLike, jpegs: Sequence[bytes]) -> None:
        """Camera frames as JPEG bytes (as the recorder stores them), at their capture times."""
        t = self._host(host_time)
        if t.size != len(jpegs):
            raise ValueError(f"camera {camera}: {t.size} times for {len(jpegs)} frames")
        if t.size:
            self.rec.send_columns(
                camera_path(camera),
                indexes=self._index(t),
                columns=rr.EncodedImage.columns(blob=list(jpegs), media_type=["image/jpeg"] * t.size),
            )

    def image(self, camera: str, host_time: float, rgb: npt.NDArray[np.uint8]) -> None:
        """One live frame, (H, W, 3) RGB, sent as JPEG (a tenth of the bytes)."""
        ok, buf = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 80])
        if not ok:
            raise ValueError(f"camera {camera}: a frame of shape {rgb.shape} does not encode as JPEG")
        self.images(camera, [host_time], [buf.tobytes()])

    def fault_seen(self, msg: m.Fault) -> None:
        """A FAULT message: its joint and detail go into the entry when the fault's bit shows latched."""
        self._fault_msgs[msg.fault] = msg

    # ---- helpers --------------------------------------------------------------------------
    def _host(self, host_time: npt.ArrayLike) -> F64:
        return np.asarray(host_time, dtype=np.float64).reshape(-1) - self.origin

    def _index(self, t: F64, board: str | None = None, clock: F64 | None = None) -> list[rr.TimeColumn]:
        idx = [rr.TimeColumn(HOST_TIME, duration=t)]
        if board is not None and clock is not None:
            idx.append(rr.TimeColumn(clock_timeline(board), duration=clock))
        return idx

    def _scalar(self, path: str, idx: list[rr.TimeColumn], values: F64) -> None:
        if path not in self._styled:  # the series' name in the plot's legend: "joint 03 target"
            self._styled.add(path)
            _, _, joint, series = path.split("/")
            self.rec.log(path, rr.SeriesLines(names=f"joint {joint} {series}"), static=True)
        self.rec.send_columns(path, indexes=idx, columns=rr.Scalars.columns(scalars=values))

    def _tips(self, board: str, t: F64, clock: F64, joints: F64) -> None:
        bucket = np.floor(t * self.tip_hz).astype(np.int64)
        keep = np.flatnonzero(bucket > np.maximum.accumulate(np.concatenate([[self._tip_bucket[board]], bucket[:-1]])))
        if keep.size == 0:
            return
        self._tip_bucket[board] = int(bucket[keep[-1]])
        path = fingertips_path(board)
        if path not in self._styled:
            self._styled.add(path)
            labels = [f"{board} finger {f}" for f in range(N_FINGERS)]
            self.rec.log(path, rr.Points3D.from_fields(colors=FINGER_COLOURS, labels=labels, radii=1.5), static=True)
        tips = self.kinematics.fk(joints[keep]).reshape(-1, 3)
        self.rec.send_columns(
            path,
            indexes=self._index(t[keep], board, clock[keep]),
            columns=rr.Points3D.columns(positions=tips).partition([N_FINGERS] * keep.size),
        )

    def _faults(self, t: F64, clock: F64, flags: npt.NDArray[np.int64]) -> None:
        first = self._flags is None  # faults latched at the first sample are "already latched"
        prev = np.concatenate([[self._flags or 0], flags[:-1]])
        rows, texts, levels = [], [], []
        for i in np.flatnonzero(flags != prev):
            now, before = int(flags[i]), int(prev[i])
            for code in m.FaultCode:
                bit = 1 << int(code)
                if code and now & bit and not before & bit:
                    rows.append(i)
                    texts.append(str(self._report(code)) + (" (already latched)" if first and i == 0 else ""))
                    levels.append(rr.TextLogLevel.ERROR)
                elif code and before & bit and not now & bit:
                    rows.append(i)
                    texts.append(f"{code.name} cleared")
                    levels.append(rr.TextLogLevel.INFO)
        self._flags = int(flags[-1])
        if rows:
            sel = np.asarray(rows)
            self.rec.send_columns(
                FAULTS,
                indexes=self._index(t[sel], "deltahand", clock[sel]),
                columns=rr.TextLog.columns(text=texts, level=levels),
            )

    def _report(self, code: m.FaultCode) -> FaultReport:
        msg = self._fault_msgs.pop(int(code), None)
        if msg is None:
            return FaultReport(code)
        return FaultReport(code, None if msg.joint == 255 else msg.joint, msg.detail, msg.mcu_time_us)


def _rows(values: npt.ArrayLike, n: int) -> F64:
    a = np.asarray(values, dtype=np.float64).reshape(n, -1)
    if a.shape[1] != N_JOINTS:
        raise ValueError(f"expected {N_JOINTS} values per row, got {a.shape[1]}")
    return a
