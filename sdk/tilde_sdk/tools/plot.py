"""Episode figures: desired vs actual joints, stream rates and gaps, and the mapping error.

    report = make_episode_plots(load_episode("demos/episode_000003"), "plots/")   # a recorder folder
    print(report.mapping_error_mm, report.figures["joints"])

The mapping error (the paper's teleoperation metric, 0.20-0.23 mm there) is the mean
absolute difference between the desired joint positions (the TeleHand's sliders, or the
host's targets) and the DeltaHand's measured ones, per joint, in mm. The two streams are
sampled at different times, so they are aligned by timestamp: the actual positions are
linearly interpolated at each desired sample's host time plus `latency_s` (default 0:
no compensation; a positive value compares the desired value with the hand's position
that much later, discounting the control loop's lag). Desired samples whose shifted time
falls outside the actual record are left out; nothing is extrapolated.

Needs matplotlib (`pip install 'tilde_sdk[plot]'`); figures are PNGs drawn with Agg.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ..desired_source import DesiredSource
    from ..recorder.reader import Episode

N_FINGERS = 4
JOINTS_PER_FINGER = 3
N_JOINTS = N_FINGERS * JOINTS_PER_FINGER
PAPER_MAPPING_ERROR_MM = (0.20, 0.23)

F64 = npt.NDArray[np.float64]


def _times(name: str, t: npt.ArrayLike) -> F64:
    a = np.asarray(t, dtype=np.float64)
    if a.ndim != 1:
        raise ValueError(f"{name}: expected a 1-D array of host times, got shape {a.shape}")
    if a.size > 1 and np.any(np.diff(a) < 0):
        raise ValueError(f"{name}: host times must not decrease")
    return a


def _joints(name: str, v: npt.ArrayLike, n: int) -> F64:
    a = np.asarray(v, dtype=np.float64)
    if a.ndim == 3 and a.shape[1:] == (N_FINGERS, JOINTS_PER_FINGER):
        a = a.reshape(a.shape[0], N_JOINTS)
    if a.shape != (n, N_JOINTS):
        raise ValueError(f"{name}: expected shape ({n}, {N_JOINTS}) to match its times, got {a.shape}")
    return a


@dataclass(frozen=True)
class EpisodeArrays:
    """What the plots need of an episode: two timed joint streams (mm) and the arrival
    times (host monotonic s) of every stream, for the rate plots."""

    desired_time: F64
    desired_mm: F64
    actual_time: F64
    actual_mm: F64
    stream_times: Mapping[str, F64] = field(default_factory=dict)
    name: str = "episode"

    def __post_init__(self) -> None:
        object.__setattr__(self, "desired_time", _times("desired_time", self.desired_time))
        object.__setattr__(self, "actual_time", _times("actual_time", self.actual_time))
        object.__setattr__(self, "desired_mm", _joints("desired_mm", self.desired_mm, self.desired_time.size))
        object.__setattr__(self, "actual_mm", _joints("actual_mm", self.actual_mm, self.actual_time.size))
        streams = {k: _times(f"stream_times[{k!r}]", v) for k, v in self.stream_times.items()}
        object.__setattr__(self, "stream_times", streams)

    @classmethod
    def from_arrays(
        cls,
        host_time: npt.ArrayLike,
        desired_mm: npt.ArrayLike,
        actual_mm: npt.ArrayLike,
        stream_times: Mapping[str, npt.ArrayLike] | None = None,
        *,
        actual_time: npt.ArrayLike | None = None,
        name: str = "episode",
    ) -> EpisodeArrays:
        """Desired and actual on one time base (`host_time`), unless `actual_time` is given."""
        t = np.asarray(host_time, dtype=np.float64)
        ta = t if actual_time is None else np.asarray(actual_time, dtype=np.float64)
        streams = {k: np.asarray(v, dtype=np.float64) for k, v in (stream_times or {}).items()}
        return cls(t, np.asarray(desired_mm), ta, np.asarray(actual_mm), streams, name)

    def save_npz(self, path: str | Path) -> Path:
        """Writes the arrays `load_episode` reads back (`stream_<name>` per stream)."""
        p = Path(path)
        streams = {f"stream_{k}": v for k, v in self.stream_times.items()}
        np.savez(
            p,
            desired_time=self.desired_time,
            desired_mm=self.desired_mm,
            actual_time=self.actual_time,
            actual_mm=self.actual_mm,
            **streams,  # type: ignore[arg-type]
        )
        return p if p.suffix == ".npz" else p.with_name(p.name + ".npz")


def from_recording(ep: Episode, desired: DesiredSource = "auto") -> EpisodeArrays:
    """The arrays of a recorded episode (tilde_sdk.recorder), on host arrival times.

    Actual: the DeltaHand's measured positions (JOINT_STATE). Desired, with "auto": the
    host's actions if the episode has any (relay, policy, replay), else the TeleHand's
    joint values (SLIDERS; twin mode), else the DeltaHand's own target after limits and
    slew; or the one named."""
    from ..recorder.desired import desired_targets
    from ..recorder.episode_format import JOINT_STATE

    js = ep.stream(JOINT_STATE)
    if js.size < 2:
        raise ValueError(f"{ep.path}: needs JOINT_STATE rows for the actual positions, has {js.size}")
    des = desired_targets(ep, desired)
    streams = {name: np.asarray(r["host_time"]) for name, r in ep.streams.items() if r.size}
    for name, cam in ep.cameras.items():
        streams[f"cam_{name}"] = cam.received_time
    return EpisodeArrays(
        des.host_time,
        des.target_mm,
        np.asarray(js["host_time"]),
        np.asarray(js["position_um"], dtype=np.float64) / 1000.0,
        streams,
        f"{ep.path.name} (desired: {des.source})",
    )


def load_episode(path: str | Path, desired: DesiredSource = "auto") -> EpisodeArrays:
    """An episode folder (the recorder's), or an `.npz` written by `EpisodeArrays.save_npz`."""
    p = Path(path)
    if p.is_dir():
        from ..recorder.reader import load_episode as load_recording

        with load_recording(p) as ep:
            return from_recording(ep, desired)
    if p.suffix != ".npz":
        raise ValueError(f"{p}: neither an episode folder nor an .npz episode file")
    with np.load(p) as z:
        need = ("desired_time", "desired_mm", "actual_time", "actual_mm")
        missing = [k for k in need if k not in z.files]
        if missing:
            raise ValueError(f"{p}: missing arrays {missing}")
        streams = {k[len("stream_") :]: z[k] for k in z.files if k.startswith("stream_")}
        return EpisodeArrays(z["desired_time"], z["desired_mm"], z["actual_time"], z["actual_mm"], streams, p.stem)


# ---- the mapping error -------------------------------------------------------------------


@dataclass(frozen=True)
class MappingError:
    """Mean |desired(t) - actual(t + latency_s)| per joint (mm), over `samples` desired samples."""

    per_joint_mm: tuple[float, ...]
    mean_mm: float
    samples: int
    latency_s: float


def sample_at(t: F64, values: F64, at: F64) -> F64:
    """`values` (n, k) sampled at times `at` by linear interpolation in `t`."""
    return np.stack([np.interp(at, t, values[:, j]) for j in range(values.shape[1])], axis=1)


def mapping_error(
    desired_time: npt.ArrayLike,
    desired_mm: npt.ArrayLike,
    actual_time: npt.ArrayLike,
    actual_mm: npt.ArrayLike,
    *,
    latency_s: float = 0.0,
) -> MappingError:
    """The paper's mapping error, aligned by timestamp (see the module docstring)."""
    ep = EpisodeArrays(np.asarray(desired_time), np.asarray(desired_mm), np.asarray(actual_time), np.asarray(actual_mm))
    if ep.actual_time.size < 2:
        raise ValueError("mapping error: need at least 2 actual samples to interpolate")
    at = ep.desired_time + latency_s
    keep = (at >= ep.actual_time[0]) & (at <= ep.actual_time[-1])
    if not np.any(keep):
        raise ValueError("mapping error: no desired sample falls within the actual record")
    actual = sample_at(ep.actual_time, ep.actual_mm, at[keep])
    per_joint = np.mean(np.abs(ep.desired_mm[keep] - actual), axis=0)
    return MappingError(tuple(float(v) for v in per_joint), float(np.mean(per_joint)), int(keep.sum()), latency_s)


# ---- stream rates ------------------------------------------------------------------------


@dataclass(frozen=True)
class StreamSummary:
    """Arrivals of one stream: mean rate, typical and worst gap."""

    frames: int
    rate_hz: float
    median_gap_ms: float
    max_gap_ms: float


def stream_summary(times: npt.ArrayLike) -> StreamSummary:
    t = _times("times", times)
    if t.size < 2:
        return StreamSummary(int(t.size), 0.0, 0.0, 0.0)
    gaps = np.diff(t) * 1e3
    span = float(t[-1] - t[0])
    rate = (t.size - 1) / span if span > 0 else 0.0
    return StreamSummary(int(t.size), rate, float(np.median(gaps)), float(np.max(gaps)))


# ---- figures -----------------------------------------------------------------------------


@dataclass(frozen=True)
class PlotReport:
    """The figures written (name -> PNG path) and the numbers behind them."""

    figures: dict[str, Path]
    mapping_error: MappingError
    streams: dict[str, StreamSummary]

    @property
    def mapping_error_mm(self) -> tuple[float, ...]:
        return self.mapping_error.per_joint_mm


def _figure(rows: int, cols: int, size: tuple[float, float]) -> tuple[Figure, Any]:
    from matplotlib.figure import Figure  # Agg canvas, no pyplot state

    fig = Figure(figsize=size, layout="constrained")
    return fig, fig.subplots(rows, cols, squeeze=False)


def plot_joints(ep: EpisodeArrays, path: Path) -> Path:
    """Desired (dashed) vs actual (solid) joint positions, one subplot per finger."""
    fig, axes = _figure(N_FINGERS, 1, (11.0, 9.0))
    starts = [float(t[0]) for t in (ep.desired_time, ep.actual_time) if t.size]
    t0 = min(starts) if starts else 0.0
    for f in range(N_FINGERS):
        ax = axes[f, 0]
        for a in range(JOINTS_PER_FINGER):
            j = f * JOINTS_PER_FINGER + a
            color = f"C{a}"
            ax.plot(ep.actual_time - t0, ep.actual_mm[:, j], lw=1.2, color=color, label=f"joint {j} actual")
            ax.plot(ep.desired_time - t0, ep.desired_mm[:, j], ls="--", lw=1.0, color=color, label=f"{j} desired")
        ax.set_ylabel(f"finger {f} (mm)")
        ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=7)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle(f"{ep.name}: desired vs actual joint positions")
    fig.savefig(path, dpi=100)
    return path


def plot_rates(ep: EpisodeArrays, path: Path, window_s: float | None = None) -> Path:
    """Per stream: the rate over time (in `window_s` bins; default about 1/30 of the
    episode, 0.05..1 s) and the inter-arrival histogram (log counts)."""
    names = sorted(ep.stream_times) or ["(no streams)"]
    fig, axes = _figure(len(names), 2, (10.0, 2.4 * len(names) + 0.6))
    for i, name in enumerate(names):
        t = ep.stream_times.get(name, np.zeros(0))
        rate_ax, gap_ax = axes[i, 0], axes[i, 1]
        if t.size >= 2:
            span = float(t[-1] - t[0])
            w = window_s if window_s is not None else min(1.0, max(0.05, span / 30))
            edges = t[0] + w * np.arange(max(1, int(span // w)) + 1)  # whole windows only
            counts, _ = np.histogram(t, edges)
            rate_ax.stairs(counts / w, edges - t[0])
            gap_ax.hist(np.diff(t) * 1e3, bins=50, log=True)
        rate_ax.set_ylabel(f"{name} (Hz)")
        rate_ax.set_ylim(bottom=0)
        rate_ax.grid(alpha=0.3)
        gap_ax.set_ylabel("count")
        gap_ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time (s)")
    axes[-1, 1].set_xlabel("inter-arrival time (ms)")
    fig.suptitle(f"{ep.name}: stream rates and gaps")
    fig.savefig(path, dpi=100)
    return path


def plot_mapping_error(err: MappingError, path: Path, title: str = "episode") -> Path:
    """Per-joint mapping error bars, the mean, and the paper's range."""
    fig, axes = _figure(1, 1, (9.0, 4.0))
    ax = axes[0, 0]
    ax.bar(range(N_JOINTS), err.per_joint_mm, color=[f"C{j // JOINTS_PER_FINGER}" for j in range(N_JOINTS)])
    ax.axhline(err.mean_mm, color="k", lw=1.0, label=f"mean {err.mean_mm:.3f} mm")
    ax.axhspan(*PAPER_MAPPING_ERROR_MM, color="g", alpha=0.15, label="paper 0.20-0.23 mm")
    ax.set_xticks(range(N_JOINTS))
    ax.set_xlabel("joint (finger = joint // 3)")
    ax.set_ylabel("mean |desired - actual| (mm)")
    ax.legend(loc="upper right")
    ax.grid(axis="y", alpha=0.3)
    ax.set_title(f"{title}: mapping error (latency compensation {err.latency_s * 1e3:g} ms)")
    fig.savefig(path, dpi=100)
    return path


def make_episode_plots(episode: EpisodeArrays, out_dir: str | Path, *, latency_s: float = 0.0) -> PlotReport:
    """Writes joints.png, rates.png and mapping_error.png into `out_dir`."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    err = mapping_error(
        episode.desired_time, episode.desired_mm, episode.actual_time, episode.actual_mm, latency_s=latency_s
    )
    figures = {
        "joints": plot_joints(episode, out / "joints.png"),
        "rates": plot_rates(episode, out / "rates.png"),
        "mapping_error": plot_mapping_error(err, out / "mapping_error.png", episode.name),
    }
    streams = {k: stream_summary(v) for k, v in sorted(episode.stream_times.items())}
    return PlotReport(figures, err, streams)
