"""`make demo`: the main job on the virtual rig, no hardware needed.

1. bring up the virtual rig: the real TeleHand image in simavr, wired by its twin
   UART to the virtual DeltaHand (the real firmware core on chip and plant models);
2. teleoperate in twin mode: a scripted operator moves the sliders, the safe engage
   ramps the DeltaHand to them, then the boards talk to each other directly;
3. record a few episodes (joint states, sliders, an in-hand camera) with a reset
   phase between them;
4. build the dataset (zarr replay buffer at 20 Hz) and export it to LeRobotDataset v3.0;
5. write the plots and print the mapping error.

    python -m tilde_sdk.tools.demo [--episodes 3] [--episode-time 5] [--out build/demo]
"""

from __future__ import annotations

import argparse
import math
import shutil
import sys
import time
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from ..camera import Camera
from ..clients.deltahand import DeltaHand
from ..clients.telehand import TeleHand
from ..dataset import BuildConfig, ReplayBuffer, build_replay_buffer, export_lerobot
from ..paths import REPO_ROOT
from ..protocol import messages as m
from ..recorder import RecordingSession, SessionConfig, SessionResult, SessionStatus, list_episodes, load_episode
from ..sim.hand_camera import hand_camera
from ..sim.rig import Pose, VirtualRig
from ..twin import Engaged, EngageProgress, engage
from .plot import from_recording, make_episode_plots


def task_pose(episode: int) -> Pose:
    """The operator's motion in episode `episode`: the fingers sweep, each joint on a smooth
    path of its own, different in every episode."""
    rate = 0.3 + 0.07 * episode

    def pose(t: float) -> list[float]:
        ramp = min(1.0, t / 0.5)  # start gently from the rest pose
        return [
            10.0 + ramp * 4.0 * math.sin(2 * math.pi * rate * (1 + 0.1 * j) * t + 0.9 * j + episode) for j in range(12)
        ]

    return pose


def rest_pose(_t: float) -> list[float]:
    return [10.0] * 12


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--episode-time", type=float, default=5.0, help="seconds per episode")
    ap.add_argument("--reset-time", type=float, default=1.0, help="seconds of reset phase between episodes")
    ap.add_argument("--out", type=Path, default=REPO_ROOT / "build" / "demo")
    args = ap.parse_args(argv)
    con = Console(highlight=False, width=None if sys.stdout.isatty() else 120)
    out: Path = args.out
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    recordings = out / "recordings"

    con.print("[bold][1/5][/] virtual rig: simavr TeleHand ⇄ twin UART ⇄ virtual DeltaHand")
    with (
        VirtualRig(workdir=out / "rig") as rig,
        TeleHand(rig.telehand_port) as tele,
        DeltaHand(rig.deltahand_port) as hand,
    ):
        for name, dev in (("TeleHand", tele), ("DeltaHand", hand)):
            assert dev.info is not None
            clock = dev.sync_clock(16)
            con.print(
                f"      {name}: {m.BoardKind(dev.info.board_kind).name} fw {dev.info.fw_major}.{dev.info.fw_minor}."
                f"{dev.info.fw_patch}, schema 0x{dev.info.schema_hash:08X} ok, best PING {clock.best_rtt * 1e3:.2f} ms"
            )

        con.print("[bold][2/5][/] twin mode: safe engage, then the boards talk directly")
        rig.operator.play(rest_pose)
        time.sleep(0.2)
        engaged = _engage(tele, hand, con)
        rep = engaged.report
        con.print(
            f"      engaged in {rep.ramp_s:.2f} s ({rep.ticks} bounded steps, largest {rep.largest_step_mm:.2f} mm); "
            f"twin link {rep.link.rx_rate_hz:.0f} frames/s, {rep.link.error_count} errors"
            if rep.link is not None
            else f"      engaged in {rep.ramp_s:.2f} s"
        )

        n, secs = args.episodes, args.episode_time
        con.print(f"[bold][3/5][/] recording {n} episodes of {secs:g} s with an in-hand camera")
        with hand_camera(hand, fps=30.0) as cam:
            cam.wait_first(5.0)
            result = _record(rig, tele, hand, cam, recordings, args, con)
        st = hand.stats(m.Port.TWIN)
        con.print(f"      twin link, whole session: {st.rx_frames} frames, {st.err_crc} CRC errors, {st.rx_lost} lost")
        engaged.stop(idle=True)
    if len(result.saved) != args.episodes:
        con.print(f"[red]expected {args.episodes} saved episodes, got {len(result.saved)} ({result.stopped_by})")
        return 1

    con.print("[bold][4/5][/] dataset: synchronised to 20 Hz (zarr replay buffer), exported to LeRobotDataset v3.0")
    built = build_replay_buffer(recordings, out / "dataset.zarr", BuildConfig(rate_hz=20.0, image_size=(96, 128)))
    rb = ReplayBuffer(built.path)
    con.print(f"      {built.path}: {rb.n_episodes} episodes, {built.steps} steps; keys {', '.join(sorted(rb.keys()))}")
    lr = export_lerobot(rb, out / "lerobot")
    con.print(f"      {lr}: meta/info.json, data/chunk-000/file-000.parquet, videos/…/file-000.mp4")

    con.print("[bold][5/5][/] plots and the paper's mapping error (mean |desired - actual| per joint)")
    table = Table("episode", "samples", "JOINT_STATE Hz", "SLIDERS Hz", "camera fps", "mapping error (mm)")
    for ep_path in list_episodes(recordings):
        with load_episode(ep_path) as ep:
            report = make_episode_plots(from_recording(ep), out / "plots" / ep_path.name)
            rates = ep.meta.get("rates", {}).get("streams", {})
            table.add_row(
                ep_path.name,
                str(report.mapping_error.samples),
                _rate(rates, "joint_state"),
                _rate(rates, "sliders"),
                _rate(rates, "cam_in_hand"),
                f"{report.mapping_error.mean_mm:.3f} (max joint {max(report.mapping_error.per_joint_mm):.3f})",
            )
    con.print(table)
    con.print(f"      figures in {out / 'plots'}; the paper reports 0.20-0.23 mm on hardware at 20 Hz")
    con.print("[bold green]demo OK")
    return 0


def _engage(tele: TeleHand, hand: DeltaHand, con: Console) -> Engaged:
    with Progress(TextColumn("      engage {task.fields[phase]:<9}"), BarColumn(), console=con) as bar:
        task = bar.add_task("", total=1.0, phase="check")

        def show(p: EngageProgress) -> None:
            bar.update(task, phase=p.phase, completed=1.0 if p.phase == "following" else 1.0 / (1.0 + p.remaining_mm))

        return engage(tele, hand, "direct", on_progress=show)


def _record(
    rig: VirtualRig,
    tele: TeleHand,
    hand: DeltaHand,
    cam: Camera,
    root: Path,
    args: argparse.Namespace,
    con: Console,
) -> SessionResult:
    cfg = SessionConfig(
        root=root,
        task="demo: scripted finger sweeps",
        num_episodes=args.episodes,
        episode_time_s=args.episode_time,
        reset_time_s=args.reset_time,
        rig={"rig": "virtual", "teleop": "direct twin"},
        calibration=tele.calibration().to_dict(),
    )
    columns = (TextColumn("      {task.description:<22}"), BarColumn(), TextColumn("{task.fields[info]}"))
    with Progress(*columns, TimeRemainingColumn(), console=con) as bar:
        task = bar.add_task("starting", total=1.0, info="")

        def show(s: SessionStatus) -> None:
            if s.event == "started":
                rig.operator.play(task_pose(s.episode_index))
            elif s.event in ("saved", "reset"):
                rig.operator.play(rest_pose)
            info = f"saved {s.saved}/{s.num_episodes}  " + "  ".join(f"{k} {v}" for k, v in s.samples.items())
            what = f"episode {s.episode_index} {s.phase}"
            bar.update(task, description=what, total=max(s.limit_s, 1e-3), completed=s.elapsed_s, info=info)
            if s.event == "warning":
                bar.console.print(f"      [yellow]{s.message}")

        return RecordingSession(cfg, deltahand=hand, telehand=tele, cameras=[cam], on_status=show).run()


def _rate(rates: dict[str, dict[str, float]], name: str) -> str:
    """A stream's mean rate from the episode's rate report, as the recorder measured it."""
    r = rates.get(name)
    return f"{r['mean_hz']:.0f}" if r and "mean_hz" in r else "-"


if __name__ == "__main__":
    sys.exit(main())
