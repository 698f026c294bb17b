"""`tilde plot EPISODE --out DIR`: the episode's figures and its mapping error."""

from __future__ import annotations

import argparse

from ..desired_source import DESIRED_SOURCES
from .common import Subparsers, Ui, add_command
from .render import kv_table, table


def register(sub: Subparsers) -> None:
    p = add_command(
        sub,
        "plot",
        _plot,
        "plot an episode: desired vs actual joints, stream rates and gaps, mapping error",
    )
    p.add_argument("episode", help="an episode (recorder folder or .npz)")
    p.add_argument("--out", required=True, help="folder for the PNGs")
    p.add_argument(
        "--desired",
        choices=DESIRED_SOURCES,
        default="auto",
        help="what was desired (default auto: host actions, else the TeleHand's sliders, else the hand's target)",
    )
    p.add_argument(
        "--latency-ms",
        type=float,
        default=0.0,
        help="compare desired at t with actual at t + this (default 0: no latency compensation)",
    )


def _plot(args: argparse.Namespace, ui: Ui) -> int:
    from ..tools.plot import load_episode, make_episode_plots

    report = make_episode_plots(load_episode(args.episode, args.desired), args.out, latency_s=args.latency_ms / 1000.0)
    ui.out.print(kv_table("figures", [(k, str(v)) for k, v in report.figures.items()]))
    err = report.mapping_error
    rows = [(str(j), str(j // 3), f"{v:.3f}") for j, v in enumerate(err.per_joint_mm)]
    ui.out.print(table("mapping error (mean |desired - actual|)", ["joint", "finger", "mm"], rows))
    ui.out.print(f"mean mapping error {err.mean_mm:.3f} mm over {err.samples} samples (paper: 0.20-0.23 mm)")
    streams = [
        (k, str(s.frames), f"{s.rate_hz:.1f}", f"{s.median_gap_ms:.2f}", f"{s.max_gap_ms:.2f}")
        for k, s in report.streams.items()
    ]
    if streams:
        ui.out.print(table("streams", ["stream", "frames", "rate (Hz)", "median gap (ms)", "max gap (ms)"], streams))
    return 0
