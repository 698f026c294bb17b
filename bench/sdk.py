"""SDK figures. Prints `BENCH <name> <value> <unit>` lines. Run with `make bench B=sdk`.

- sdk.cpu_pct_2x1khz: CPU of the SDK process (all its threads: readers, recorder
  writer), in % of one core, while it streams two boards at 1 kHz each (JOINT_STATE and
  SLIDERS) and records them. The boards are stand-ins (bench/frame_source.py, each its
  own process, not counted), because no real board streams JOINT_STATE at 1 kHz: the
  DeltaHand's control loop, and so its stream, tops out at 500 Hz.
- sdk.relay_latency_p99_ms: host-relayed twin (tilde_sdk.twin.Relay) between the
  simavr TeleHand and the virtual DeltaHand, not wired to each other. From a TeleHand
  SLIDERS frame (the firmware writing its last byte to UART0) to the DeltaHand's firmware
  accepting the relayed SET_TARGETS (its trace), joined at the frame's scan time and the
  SET_TARGETS sequence number. Both simulators run with --trace-wall, so every simulated
  instant has the host CLOCK_MONOTONIC span of the run slice it ran in
  (tilde_sdk.sim.wall_trace): the frame counts from its slice's start, the target from its
  slice's end, an upper bound within two slices (~0.1 ms). Also printed:
  - sdk.relay_scan_to_target_p99_ms: from the scan the frame carries (SLIDERS.mcu_time_us),
    which adds the firmware's 12-channel scan and the frame's bytes at 1 Mbaud (~2.6 ms);
  - sdk.relay_host_p99_ms: the host's share alone (SLIDERS read to SET_TARGETS written);
  - sdk.relay_latency_calm_p99_ms: the frames whose path met no host pause. A separate
    process sleeping 0.5 ms at a time records when it woke more than 2 ms late; on this
    project's VMs that happens 50-110 times in 10 s (4-10 % of the time, up to 100 ms,
    even under SCHED_FIFO: the guest itself stops), and the end-to-end p99 moves with it.
- sdk.recorder_drop_frames_10min: frames the recorder lost while recording both 1 kHz
  streams plus a 30 fps 240x320 camera for 10 minutes (`--minutes`): writer-queue drops,
  sequence gaps on the links, and gaps in the recorded rows' sequence numbers. Frames a
  camera skipped before delivering anything (index gaps at the source, here the
  synthetic camera's own pacing on a busy host) are printed apart: they never reached
  the recorder.
"""

from __future__ import annotations

import argparse
import contextlib
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

ROOT = Path(__file__).resolve().parent.parent
SOURCE = ROOT / "bench" / "frame_source.py"

from tilde_sdk.camera import SyntheticCamera, pattern  # noqa: E402
from tilde_sdk.clients.deltahand import DeltaHand  # noqa: E402
from tilde_sdk.clients.telehand import TeleHand  # noqa: E402
from tilde_sdk.link.device import Device  # noqa: E402
from tilde_sdk.protocol import messages as m  # noqa: E402
from tilde_sdk.recorder import (  # noqa: E402
    RecordingSession,
    SessionConfig,
    SessionResult,
    SessionStatus,
    load_episode,
)
from tilde_sdk.sim.deltahand_sim import VirtualDeltaHand  # noqa: E402
from tilde_sdk.sim.rig import ScriptedOperator, sine_pose  # noqa: E402
from tilde_sdk.sim.telehand_sim import VirtualTeleHand  # noqa: E402
from tilde_sdk.sim.wall_trace import read_wall_map, uart_frames  # noqa: E402
from tilde_sdk.twin import Forwarded, Relay  # noqa: E402


@contextlib.contextmanager
def stand_in_boards() -> Iterator[tuple[Device, Device]]:
    procs = [
        subprocess.Popen([sys.executable, str(SOURCE), "--kind", k, "--hz", "1000"], stdout=subprocess.PIPE, text=True)
        for k in ("joint_state", "sliders")
    ]
    try:
        paths = [p.stdout.readline().strip() for p in procs if p.stdout is not None]
        with Device(paths[0], handshake=False) as hand, Device(paths[1], handshake=False) as tele:
            yield hand, tele
    finally:
        for p in procs:
            p.kill()
            p.wait()


def cpu_seconds() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def record(
    root: Path,
    hand: Device,
    tele: Device,
    seconds: float,
    cameras: list[SyntheticCamera],
    on_status: Callable[[SessionStatus], None] | None = None,
) -> SessionResult:
    cfg = SessionConfig(
        root=root,
        task="bench",
        num_episodes=1,
        episode_time_s=seconds,
        reset_time_s=0.0,
        target_rates={"joint_state": 1000.0, "sliders": 1000.0},
    )
    return RecordingSession(cfg, deltahand=hand, telehand=tele, cameras=cameras, on_status=on_status).run()


def bench_cpu(seconds: float) -> None:
    marks: dict[str, tuple[float, float]] = {}

    def mark(s: SessionStatus) -> None:  # CPU over the recording phase only, not set-up and finish
        if s.event in ("started", "saved"):
            marks[s.event] = (cpu_seconds(), time.monotonic())

    with tempfile.TemporaryDirectory() as tmp, stand_in_boards() as (hand, tele):
        time.sleep(0.5)
        lost0 = hand.link.lost + tele.link.lost
        result = record(Path(tmp), hand, tele, seconds, [], mark)
        lost = hand.link.lost + tele.link.lost - lost0
        with load_episode(result.saved[0]) as ep:
            rows = {k: len(v) for k, v in ep.streams.items()}
    (c0, t0), (c1, t1) = marks["started"], marks["saved"]
    pct = (c1 - c0) / (t1 - t0) * 100.0
    print(f"BENCH sdk.cpu_pct_2x1khz {pct:.1f} % of one core (target <= 15; over {t1 - t0:.1f} s of recording)")
    print(f"# recorded rows {rows}, {lost} frames lost by sequence number")


def bench_drops(minutes: float) -> None:
    with tempfile.TemporaryDirectory() as tmp, stand_in_boards() as (hand, tele):
        cam = SyntheticCamera(pattern("checker", (240, 320)), name="in_hand", fps=30.0)
        with cam:
            cam.wait_first(5.0)
            time.sleep(0.5)
            lost0 = hand.link.lost + tele.link.lost
            result = record(Path(tmp), hand, tele, minutes * 60.0, [cam])
            lost = hand.link.lost + tele.link.lost - lost0
        with load_episode(result.saved[0]) as ep:
            rates = ep.meta["rates"]["streams"]
            row_gaps = sum(_seq_gaps(ep.streams[k]["seq"]) for k in ("joint_state", "sliders"))
    dropped = sum(int(r["dropped"]) for r in rates.values())
    source = sum(int(r["source_drops"]) for r in rates.values())
    total = dropped + lost + row_gaps
    print(f"BENCH sdk.recorder_drop_frames_10min {total} frames (target 0; {minutes:g} min)")
    detail = ", ".join(f"{k} {r['samples']} at {r['mean_hz']:.1f} Hz" for k, r in rates.items() if r["samples"])
    print(f"# writer-queue drops {dropped}, link sequence gaps {lost}, recorded-row gaps {row_gaps}; {detail}")
    print(f"# camera frames skipped at the source (not delivered): {source}")


def _seq_gaps(seq: npt.NDArray[Any]) -> int:
    """Frames missing between consecutive rows, by their 16-bit sequence numbers."""
    d = np.diff(np.asarray(seq, dtype=np.int64))
    return int(np.sum(np.mod(d - 1, 65536)))


def _trace_targets(trace: Path) -> dict[int, list[int]]:
    """seq -> DeltaHand clock (us) of each host target frame its firmware accepted."""
    out: dict[int, list[int]] = {}
    for line in trace.read_text().splitlines():
        p = line.split()
        if len(p) == 4 and p[1] == "targets" and p[2] == "host":
            out.setdefault(int(p[3]), []).append(int(p[0]))
    return out


# A process of its own that only sleeps 0.5 ms at a time and reports when it woke late: what
# the relay's processes suffer from the host itself (on a VM, pauses of the whole guest).
PAUSE_PROBE = """
import sys, time
end, last, out = time.monotonic() + float(sys.argv[1]), time.monotonic(), []
while last < end:
    time.sleep(0.0005)
    now = time.monotonic()
    if now - last > 0.002:
        out.append(f"{last:.6f} {now:.6f}")
    last = now
print("\\n".join(out))
"""


def _overlaps(spans: npt.NDArray[np.float64], t0: float, t1: float) -> bool:
    """Does [t0, t1] meet any of the (sorted, disjoint) spans?"""
    i = int(np.searchsorted(spans[:, 1], t0)) if len(spans) else 0
    return i < len(spans) and spans[i, 0] <= t1


def bench_relay(seconds: float) -> None:
    forwarded: list[Forwarded] = []
    with tempfile.TemporaryDirectory() as tmp:
        ttrace, htrace = Path(tmp) / "tele.trace", Path(tmp) / "hand.trace"
        wall = ["--trace-wall"]
        with (
            VirtualTeleHand(mode="realtime", eeprom=Path(tmp) / "e.bin", trace=ttrace, extra_args=wall) as tsim,
            VirtualDeltaHand(mode="realtime", storage=Path(tmp) / "f.bin", trace=htrace, extra_args=wall) as hsim,
            TeleHand(tsim.uart0) as tele,
            DeltaHand(hsim.host) as hand,
        ):
            op = ScriptedOperator(tsim)
            op.play(lambda t: [10.0] * 12)
            time.sleep(0.3)
            with Relay(tele, hand, on_forward=forwarded.append) as relay:
                hand.position_mode()
                op.play(sine_pose(amplitude_mm=3.0))
                probe = subprocess.Popen(
                    [sys.executable, "-c", PAUSE_PROBE, str(seconds)], stdout=subprocess.PIPE, text=True
                )
                pauses_text, _ = probe.communicate()
                stats = relay.stats()
            op.stop()
        # The simulators flush their traces on exit; both are closed here.
        accepted = _trace_targets(htrace)
        frame_end = {p.message.mcu_time_us: c for c, p in uart_frames(ttrace) if isinstance(p.message, m.Sliders)}
        tmap, hmap = read_wall_map(ttrace), read_wall_map(htrace)
    pauses = np.asarray([[float(x) for x in ln.split()] for ln in pauses_text.split("\n") if ln.strip()]).reshape(-1, 2)
    rows: list[tuple[float, float, float, bool]] = []  # (frame to target, scan to target, host share) ms, paused
    unmapped = 0
    for f in forwarded:
        # Each board instant ran within its simulator's run slice (`wall` lines): the frame
        # counts from the earliest its last byte can have left the TeleHand, the target from
        # the latest the DeltaHand can have accepted it: an upper bound, within two slices.
        sent = tmap.bounds(frame_end[f.source_mcu_us]) if f.source_mcu_us in frame_end else None
        # micros() = cycles / 16 a few us after start, so cycle 16 * us is at or before the scan
        scan = tmap.bounds(16 * f.source_mcu_us)
        # Sequence numbers wrap at 65536: the first acceptance after the source frame arrived (the
        # DeltaHand often has it before the host's write() call has returned).
        ends = [hb[1] for t in accepted.get(f.seq, ()) if (hb := hmap.bounds(1000 * t + 999)) is not None]
        after = [t for t in ends if t >= f.source_host_time]
        if sent is None or scan is None or not after:
            unmapped += 1
            continue
        t_acc = min(after)
        paused = _overlaps(pauses, scan[0], t_acc)
        host_ms = (f.host_time - f.source_host_time) * 1e3
        rows.append(((t_acc - sent[0]) * 1e3, (t_acc - scan[0]) * 1e3, host_ms, paused))
    if not rows:
        print("# relay: no frame matched")
        return
    a = np.asarray([r[:3] for r in rows])
    calm = a[[not r[3] for r in rows]]
    p99 = float(np.percentile(a[:, 0], 99))
    print(
        f"BENCH sdk.relay_latency_p99_ms {p99:.2f} ms (target <= 5; TeleHand frame sent to DeltaHand target "
        f"accepted, {len(a)} of {len(forwarded)} frames; {unmapped} outside the traced slices)"
    )
    if len(calm):
        print(
            f"BENCH sdk.relay_latency_calm_p99_ms {np.percentile(calm[:, 0], 99):.2f} ms (the {len(calm)} frames "
            f"whose path met no host pause)"
        )
    scan_p99 = float(np.percentile(a[:, 1], 99))
    print(f"BENCH sdk.relay_scan_to_target_p99_ms {scan_p99:.2f} ms (from the scan the frame carries)")
    print(f"BENCH sdk.relay_host_p99_ms {stats.latency_p99_ms:.2f} ms (SLIDERS read to SET_TARGETS written)")
    print(f"BENCH sdk.relay_rate_hz {stats.board_rate_hz:.0f} Hz (target >= 500, per TeleHand second)")
    q = np.percentile(a, [50, 99], axis=0)
    print(
        f"# median / p99 ms: frame to target {q[0, 0]:.2f} / {q[1, 0]:.2f}, scan to target {q[0, 1]:.2f} / "
        f"{q[1, 1]:.2f}, host share {q[0, 2]:.2f} / {q[1, 2]:.2f}; max frame to target {a[:, 0].max():.2f}; "
        f"forwarded {stats.forwarded}, dropped {stats.dropped}"
    )
    paused_s = float(np.sum(pauses[:, 1] - pauses[:, 0])) if len(pauses) else 0.0
    longest = float(np.max(pauses[:, 1] - pauses[:, 0])) * 1e3 if len(pauses) else 0.0
    print(
        f"# host pauses (a 0.5 ms sleeper woke > 2 ms late): {len(pauses)} in {seconds:g} s, {paused_s * 1e3:.0f} ms "
        f"in all, longest {longest:.1f} ms; {len(a) - len(calm)} frames met one"
    )
    slices = [float(np.percentile((mp.wall1 - mp.wall0) * 1e3, 99)) for mp in (tmap, hmap)]
    print(f"# run slices p99 (the bound's slack each side): TeleHand {slices[0]:.3f} ms, DeltaHand {slices[1]:.3f} ms")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", choices=["cpu", "relay", "drops"], default=None)
    ap.add_argument("--seconds", type=float, default=10.0, help="for cpu and relay")
    ap.add_argument("--minutes", type=float, default=10.0, help="for drops")
    args = ap.parse_args()
    parts: dict[str, Callable[[], None]] = {
        "cpu": lambda: bench_cpu(args.seconds),
        "relay": lambda: bench_relay(args.seconds),
        "drops": lambda: bench_drops(args.minutes),
    }
    for name, fn in parts.items():
        if args.only in (None, name):
            fn()


if __name__ == "__main__":
    main()
