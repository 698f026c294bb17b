"""What the main job shows and writes besides its data: the stage progress bar, the mp4 of evaluation
episodes, the evaluation plot and the demonstrations' desired-against-actual plots."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from tilde_policy.pipeline.results import EvalEpisode, success_rate
from tilde_sdk.recorder import load_episode
from tilde_sdk.tools.plot import from_recording, make_episode_plots


def stage_progress(con: Console) -> Progress:
    """The stage bar: what, progress, count, detail, time so far."""
    return Progress(
        TextColumn("      {task.description:<24}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[info]}"),
        TimeElapsedColumn(),
        console=con,
    )


def write_video(episodes: list[list[npt.NDArray[np.uint8]]], path: Path, fps: float = 15.0) -> Path:
    """The evaluation episodes' in-hand frames, one after another, as an H.264 mp4 (PyAV)."""
    import av

    frames = [f for ep in episodes for f in ep]
    if not frames:
        raise ValueError("no frames to write")
    h, w = frames[0].shape[:2]
    with av.open(str(path), "w") as container:
        stream = container.add_stream("libx264", rate=int(fps))
        stream.width, stream.height = w - w % 2, h - h % 2
        stream.pix_fmt = "yuv420p"
        for f in frames:
            frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(f[: stream.height, : stream.width]), format="rgb24")
            for packet in stream.encode(frame):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return path


def write_plot(
    ev: Sequence[EvalEpisode],
    losses: list[tuple[int, float]],
    path: Path,
    error_label: str = "block to goal at the end (mm)",
    tolerance: float | None = 4.0,
) -> Path:
    """Training loss, the task's error at the end of each evaluation episode (with the task's
    tolerance line where it has one), time to first success."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(14, 4))
    if losses:
        s, v = zip(*losses, strict=True)
        ax[0].plot(s, v)
        ax[0].set_yscale("log")
    ax[0].set(title="training loss", xlabel="step")
    colors = ["tab:green" if e.success else "tab:red" for e in ev]
    ax[1].bar(range(len(ev)), [e.error for e in ev], color=colors)
    if tolerance is not None:
        ax[1].axhline(tolerance, color="k", ls="--", lw=1, label=f"tolerance {tolerance:g}")
        ax[1].legend()
    ax[1].set(title=f"evaluation: success {success_rate(ev):.0%} ({len(ev)} episodes)", xlabel="episode",
              ylabel=error_label)  # fmt: skip
    firsts = [e.first_success_s for e in ev if e.first_success_s is not None]
    ax[2].hist(firsts, bins=10)
    ax[2].set(title="time to first success", xlabel="s")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def write_episode_plots(recorded: list[Path], out: Path, con: Console) -> list[float]:
    """`tilde plot` figures of a few demonstrations; returns their mapping errors (the paper's figure:
    mean |desired - actual| per joint, mm)."""
    errors = []
    for path in recorded:
        with load_episode(path) as ep:
            report = make_episode_plots(from_recording(ep), out / path.name)
        errors.append(report.mapping_error.mean_mm)
        con.print(f"      {out / path.name}: mapping error {report.mapping_error.mean_mm:.3f} mm (paper: 0.20-0.23)")
    return errors
