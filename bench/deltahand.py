"""DeltaHand figures: the real firmware core on the virtual DeltaHand (timed I2C bus,
register-level chip models, actuator plants), plus the exact Cortex-M0 cost of a
control step, and twin mode end to end with the real TeleHand image in simavr.

Prints `BENCH <name> <value> <unit>` lines. Run with `make bench B=deltahand`.

- deltahand.bus_*: the I2C schedule's bus time per cycle at 400 kHz
  (build/native/.../tilde_bench_bus: the real drivers against the chip models).
- deltahand.control_hz: control steps per simulated second (STATS.loop_hz), while
  tracking a moving trajectory (every motor register changing), with the loop's own
  jitter and overruns.
- deltahand.state_hz: JOINT_STATE frames received per simulated second.
- deltahand.m0_step_instructions: one 12-joint control step (PID + safety) on the
  emulated Cortex-M0 (tools/m0_count.py).
- deltahand.tracking_rms_mm: the SIL tracking scenario (hil/deltahand_scenarios.py).
- deltahand.host_link_rate / host_flood_rate / host_flood_ping_ms: 1 MiB of mixed
  valid and invalid frames (hil/host_flood.py) on the host pty. The link rate is what
  the firmware reads with its input never empty (the same bytes in 100-frame writes,
  lockstep); the flood rate is the same bytes in ONE os.write, realtime, both on the
  board's clock; then the wall time a PING takes to be answered (issue 21).
- twin.latency_p99_ms: a slider's pin voltage step on the simavr TeleHand to the
  DeltaHand's target update (the frame accepted by its supervisor). Two segments,
  each timed by its own simulator and joined at the twin frame's sequence number:
  pin step -> last bit of the first twin frame carrying it (TeleHand cycles), and
  that frame's last byte at the DeltaHand's Serial1 -> target update (DeltaHand
  clock). The pty between the two processes stands for the wire, whose byte time
  is counted in the first segment.
"""

from __future__ import annotations

import argparse
import random
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from hil import deltahand_scenarios as sc  # noqa: E402
from hil import host_flood as hf  # noqa: E402
from hil.deltahand_rig import DeltaHandRig  # noqa: E402
from tilde_sdk.link.device import Device  # noqa: E402
from tilde_sdk.protocol import StreamDecoder  # noqa: E402
from tilde_sdk.protocol import messages as m  # noqa: E402
from tilde_sdk.sim.deltahand_sim import VirtualDeltaHand  # noqa: E402
from tilde_sdk.sim.telehand_sim import SLIDER_PINS, VirtualTeleHand  # noqa: E402

BUS_BENCH = ROOT / "build" / "native" / "firmware" / "sim" / "models" / "tilde_bench_bus"
TELE_HZ = 16_000_000
TWIN_BYTE_CYCLES = TELE_HZ * 10 // m.TWIN_BAUD


def bench_bus() -> None:
    if not BUS_BENCH.exists():
        print(f"# {BUS_BENCH} missing: run `make native`")
        return
    out = subprocess.run([str(BUS_BENCH)], check=True, capture_output=True, text=True).stdout
    for line in out.splitlines():
        if line.startswith("BENCH ") or line.startswith("#"):
            print(line)


def bench_rates(seconds: float) -> None:
    with tempfile.TemporaryDirectory() as tmp, VirtualDeltaHand(mode="lockstep", storage=Path(tmp) / "f.bin") as sim:
        rig = DeltaHandRig(sim, sim.host)
        with Device(sim.host, timeout=2.0, handshake=False) as dev:
            rig.call(dev.hello)
            log = sc.StateLog(dev)
            sc.enter_position(rig, dev)
            sc.hold(rig, dev, sc.tracking_trajectory(0.0), 1.0)  # the approach from rest is not steady state
            rig.call(dev.stats)  # restarts the jitter figure
            t0, t1 = sc.stream(rig, dev, sc.tracking_trajectory, seconds, dt_us=1000)
            states = [s for s in log.wait_until(t1 - 10_000) if t0 <= s.mcu_time_us <= t1]
            stats = rig.call(dev.stats)
            log.close()
    span = (states[-1].mcu_time_us - states[0].mcu_time_us) / 1e6
    print(f"BENCH deltahand.control_hz {stats.loop_hz} Hz (target >= 250; STATS over the last simulated second)")
    print(f"BENCH deltahand.loop_jitter_us {stats.loop_jitter_us} us (worst period deviation)")
    print(f"BENCH deltahand.loop_overruns {stats.loop_overruns}")
    print(f"BENCH deltahand.state_hz {(len(states) - 1) / span:.1f} Hz (target >= 200)")


def bench_m0() -> None:
    cmd = [sys.executable, str(ROOT / "tools" / "m0_count.py")]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True)
    for line in out.stdout.splitlines():
        if "deltahand.m0_step_instructions" in line:
            n = int(line.split()[2])
            print(f"BENCH deltahand.m0_step_instructions {n} instructions (target <= 3000)")


def bench_tracking(seconds: float) -> None:
    with tempfile.TemporaryDirectory() as tmp, VirtualDeltaHand(mode="lockstep", storage=Path(tmp) / "f.bin") as sim:
        rig = DeltaHandRig(sim, sim.host)
        with Device(sim.host, timeout=2.0, handshake=False) as dev:
            rig.call(dev.hello)
            r = sc.tracking(rig, dev, seconds=seconds)
    print(
        f"BENCH deltahand.tracking_rms_mm {r.rms_mm:.4f} mm (target <= 0.2; peak speed "
        f"{sc.tracking_peak_speed_mm_s():.1f} mm/s, components {sc.TRACK_COMPONENTS} Hz/um)"
    )
    print(f"BENCH deltahand.tracking_max_mm {r.max_mm:.3f} mm")
    with tempfile.TemporaryDirectory() as tmp, VirtualDeltaHand(mode="lockstep", storage=Path(tmp) / "f.bin") as sim:
        rig = DeltaHandRig(sim, sim.host)
        with Device(sim.host, timeout=2.0, handshake=False) as dev:
            rig.call(dev.hello)
            s = sc.step_response(rig, dev)
    print(f"BENCH deltahand.step_settle_2pct_s {max(s.settle_s):.3f} s (0 -> 10 mm, worst joint)")
    print(f"BENCH deltahand.step_overshoot_pct {max(s.overshoot_pct):.2f} %")


def bench_flood() -> None:
    flood = hf.build_flood("deltahand")
    with VirtualDeltaHand(mode="lockstep") as sim:
        client = hf.HostClient(sim.host)
        try:
            hf.enter_position(client, hf.lockstep_advance(sim))
            ref = hf.run_reference(sim, client, flood)
        finally:
            client.close()
    with VirtualDeltaHand(mode="realtime") as sim:
        client = hf.HostClient(sim.host)
        try:
            hf.enter_position(client, lambda: time.sleep(0.002))
            r = hf.run_flood(client, flood, timeout_s=60.0)
        finally:
            client.close()
    exact = "counters exact" if r.delta == r.want else f"COUNTERS DIFFER {r.delta} != {r.want}"
    print(
        f"BENCH deltahand.host_link_rate {ref.rate_bytes_s / 1e3:.1f} KB/s (1 MiB in {ref.writes} writes, "
        f"never dry: {ref.min_queued > 0})"
    )
    print(
        f"BENCH deltahand.host_flood_rate {r.rate_bytes_s / 1e3:.1f} KB/s (one write; target >= 90 % of "
        f"host_link_rate; {exact})"
    )
    print(f"BENCH deltahand.host_flood_ping_ms {r.ping_latency_s * 1e3:.2f} ms (target <= 100)")


def _tele_frames(trace: Path, after: int) -> list[tuple[int, int, m.SetTargets]]:
    """(cycle after the last bit, seq, frame) of each twin frame the TeleHand sent."""
    out = []
    dec = StreamDecoder()
    for line in trace.read_text().splitlines():
        p = line.split()
        if len(p) == 3 and p[1] == "tx1":
            c = int(p[0])
            for pkt in dec.feed(bytes.fromhex(p[2])):
                if c > after and isinstance(pkt.message, m.SetTargets):
                    out.append((c + TWIN_BYTE_CYCLES, pkt.seq, pkt.message))
    return out


def _hand_segments(trace: Path) -> dict[int, float]:
    """seq -> us from the frame's last byte at Serial1 to the target update."""
    end_of: dict[int, int] = {}
    seg: dict[int, float] = {}
    dec = StreamDecoder()
    for line in trace.read_text().splitlines():
        p = line.split()
        if len(p) == 3 and p[1] == "rx1":
            t = int(p[0])
            for pkt in dec.feed(bytes.fromhex(p[2])):
                end_of[pkt.seq] = t
        elif len(p) == 4 and p[1] == "targets" and p[2] == "twin":
            seq = int(p[3])
            if seq in end_of:
                seg[seq] = float(int(p[0]) - end_of[seq])
    return seg


def bench_twin(steps: int) -> None:
    rng = random.Random(11)
    slider, pin = 0, SLIDER_PINS[0]
    joint = m.PARAMS[int(m.ParamId.CAL_JOINT_MAP)].default_for(slider)
    with tempfile.TemporaryDirectory() as tmp:
        tt, ht = Path(tmp) / "tele.trace", Path(tmp) / "hand.trace"
        with (
            VirtualTeleHand(mode="realtime", eeprom=Path(tmp) / "e.bin", trace=tt) as tele,
            VirtualDeltaHand(mode="realtime", twin=f"dev:{tele.uart1}", storage=Path(tmp) / "f.bin", trace=ht) as hand,
            Device(tele.uart0, timeout=2.0) as tdev,
            Device(hand.host, timeout=2.0) as ddev,
        ):
            tdev.set_param("TWIN_ENABLE", 1)
            ddev.set_mode(m.Mode.TWIN)
            start = tele.time_us() + 200_000
            for k in range(steps):
                tele.set_mv(pin, (1500, 3500)[k % 2], at_us=start + k * 20_000 + rng.randrange(17_000))
            end = start + steps * 20_000 + 100_000
            while tele.time_us() < end:
                time.sleep(0.02)
            tele.stats()
            hand.stats()
        events = []
        for line in tt.read_text().splitlines():
            p = line.split()
            if len(p) == 4 and p[1] == "adc" and int(p[2]) == pin and int(p[0]) >= start * 16:
                events.append(int(p[0]))
        frames = _tele_frames(tt, start * 16 - 640_000)
        seg = _hand_segments(ht)
    lat: list[float] = []
    fi = 0
    for c in events:
        while fi < len(frames) and frames[fi][0] - TWIN_BYTE_CYCLES <= c:
            fi += 1
        if fi == 0 or fi >= len(frames):
            continue
        before = frames[fi - 1][2].target_um[joint]
        j = fi
        while j < len(frames) and abs(frames[j][2].target_um[joint] - before) < 100:
            j += 1
        if j < len(frames) and frames[j][1] in seg:
            lat.append((frames[j][0] - c) / TELE_HZ * 1e3 + seg[frames[j][1]] / 1e3)
    if not lat:
        print("# twin: no matched frames")
        return
    lat.sort()
    p99 = lat[min(len(lat) - 1, int(0.99 * len(lat)))]
    print(f"BENCH twin.latency_p99_ms {p99:.3f} ms (target <= 5; {len(lat)} steps)")
    print(f"BENCH twin.latency_median_ms {statistics.median(lat):.3f} ms")
    print(f"BENCH twin.deltahand_segment_p99_us {sorted(seg.values())[int(0.99 * (len(seg) - 1))]:.0f} us")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="simulated seconds for the rate figures")
    ap.add_argument("--track-seconds", type=float, default=6.0)
    ap.add_argument("--twin-steps", type=int, default=200)
    ap.add_argument("--only", choices=["bus", "rates", "m0", "tracking", "flood", "twin"], default=None)
    args = ap.parse_args()
    parts: dict[str, Callable[[], None]] = {
        "bus": bench_bus,
        "rates": lambda: bench_rates(args.seconds),
        "m0": bench_m0,
        "tracking": lambda: bench_tracking(args.track_seconds),
        "flood": bench_flood,
        "twin": lambda: bench_twin(args.twin_steps),
    }
    for name, fn in parts.items():
        if args.only in (None, name):
            fn()


if __name__ == "__main__":
    main()
