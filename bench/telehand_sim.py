"""TeleHand figures, cycle-accurate: the real Mega image in simavr (the virtual TeleHand).

Prints `BENCH <name> <value> <unit>` lines. Run with `make bench B=telehand`.

- telehand.scan_hz: full 12-slider scans per second (the firmware's STATS.loop_hz,
  checked against the SLIDERS timestamps).
- telehand.stream_hz_1mbaud / _115200: SLIDERS frames received per simulated second.
- telehand.latency_p99_ms: slider voltage step at the pin (the simulator's ADC input
  change, exact cycle) to the last bit of the first twin SET_TARGETS frame on UART1
  that carries it (its delimiter's stamp + one byte time), over many steps at random
  phases; also with the other 11 sliders moving all the while (_others_moving).
- telehand.cpu_idle_pct: the firmware's own idle measure (STATS.idle_permille).
- telehand.sim_host_cpu_pct: what the simulator itself costs the host in realtime mode,
  in % of one core (every rig run pays it; 96 % before slices had a 50 us minimum).
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
import random
import statistics
import tempfile
import time
from pathlib import Path

from tilde_sdk.link.device import Device
from tilde_sdk.protocol import StreamDecoder
from tilde_sdk.protocol import messages as m
from tilde_sdk.sim.telehand_sim import SLIDER_PINS, VirtualTeleHand

CPU_HZ = 16_000_000
BYTE_CYCLES_TWIN = CPU_HZ * 10 // m.TWIN_BAUD  # one 8N1 byte on the twin link


def wait_sim(sim: VirtualTeleHand, us: int) -> None:
    end = sim.time_us() + us
    while sim.time_us() < end:
        time.sleep(0.01)


def sliders_rate(dev: Device, sim: VirtualTeleHand, seconds: float) -> tuple[float, float]:
    """SLIDERS frames received per MCU second (received frames over the span of their
    own stamps), and the scan rate the stamps show (SLIDERS_HZ = SCAN_HZ by default, so
    consecutive frames carry consecutive scans)."""
    stamps: list[int] = []
    unsubscribe = dev.subscribe(m.Sliders, lambda rec: stamps.append(rec.message.mcu_time_us))  # type: ignore[attr-defined]
    wait_sim(sim, int(seconds * 1e6))
    unsubscribe()
    span_s = (stamps[-1] - stamps[0]) / 1e6
    gaps = [b - a for a, b in itertools.pairwise(stamps)]
    return (len(stamps) - 1) / span_s, 1e6 / statistics.median(gaps)


def twin_frames(trace: Path, after_cycle: int) -> list[tuple[int, m.SetTargets]]:
    """(cycle of the delimiter byte, frame) for every SET_TARGETS on UART1 after a cycle."""
    out: list[tuple[int, m.SetTargets]] = []
    dec = StreamDecoder()
    for line in trace.read_text().splitlines():
        parts = line.split()
        if len(parts) != 3 or parts[1] != "tx1":
            continue
        cycle = int(parts[0])
        for pkt in dec.feed(bytes.fromhex(parts[2])):
            if cycle > after_cycle and isinstance(pkt.message, m.SetTargets):
                out.append((cycle, pkt.message))
    return out


def adc_events(trace: Path, ch: int) -> list[tuple[int, int]]:
    events = []
    for line in trace.read_text().splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[1] == "adc" and int(parts[2]) == ch:
            events.append((int(parts[0]), int(parts[3])))
    return events


def step_latency(sim: VirtualTeleHand, trace: Path, steps: int, others_moving: bool) -> tuple[float, float, float, int]:
    """Steps slider 0 (pin A0, joint 6; scanned first, so it waits longest) at random
    phases 20 ms apart; optionally the other 11 sliders move all the while."""
    rng = random.Random(7)
    slider = 0
    pin = SLIDER_PINS[slider]
    joint = m.PARAMS[int(m.ParamId.CAL_JOINT_MAP)].default_for(slider)
    levels = (1500, 3500)
    start_us = sim.time_us() + 100_000
    start_cycle = start_us * 16
    for k in range(steps):
        sim.set_mv(pin, levels[k % 2], at_us=start_us + k * 20_000 + rng.randrange(20_000 - 3_000))
    if others_moving:
        for t in range(0, steps * 20_000, 2_000):
            for s in range(1, 12):
                mv = 2500 + int(2000 * math.sin(2 * math.pi * (0.5 + 0.2 * s) * t / 1e6 + s))
                sim.set_mv(SLIDER_PINS[s], mv, at_us=start_us + t)
    wait_sim(sim, steps * 20_000 + 150_000)
    sim.stats()  # flushes the trace
    events = [(c, mv) for c, mv in adc_events(trace, pin) if c >= start_cycle]
    frames = twin_frames(trace, start_cycle - 40_000 * 16)
    lat_ms: list[float] = []
    fi = 0
    for c_step, _mv in events:
        while fi < len(frames) and frames[fi][0] <= c_step:
            fi += 1
        if fi == 0 or fi >= len(frames):
            continue
        before = frames[fi - 1][1].target_um[joint]
        j = fi
        while j < len(frames) and abs(frames[j][1].target_um[joint] - before) < 100:
            j += 1
        if j < len(frames):
            done = frames[j][0] + BYTE_CYCLES_TWIN
            lat_ms.append((done - c_step) / CPU_HZ * 1e3)
    lat_ms.sort()
    p99 = lat_ms[min(len(lat_ms) - 1, int(0.99 * len(lat_ms)))]
    return p99, statistics.median(lat_ms), lat_ms[-1], len(lat_ms)


def process_cpu_pct(pid: int, seconds: float) -> float:
    """CPU of process `pid` over `seconds` of wall time, in % of one core (/proc/PID/stat)."""

    def cpu_s() -> float:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    c0, t0 = cpu_s(), time.monotonic()
    time.sleep(seconds)
    return (cpu_s() - c0) / (time.monotonic() - t0) * 100.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="simulated seconds per rate measurement")
    ap.add_argument("--steps", type=int, default=400, help="slider steps for the latency figure")
    ap.add_argument("--sliders-twin-hz", type=int, default=None, help="override SLIDERS_TWIN_HZ (diagnostics)")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="tilde_bench_"))
    trace = tmp / "trace.txt"
    with VirtualTeleHand(mode="fast", trace=trace, eeprom=tmp / "eeprom.bin") as sim, Device(sim.uart0) as dev:
        # Defaults: SCAN_HZ 1000, SLIDERS_HZ 1000, twin off.
        rate, scan_hz = sliders_rate(dev, sim, args.seconds)
        st = dev.stats()
        print(f"BENCH telehand.scan_hz {scan_hz:.1f} Hz (from SLIDERS stamps; STATS.loop_hz {st.loop_hz})")
        print(f"BENCH telehand.stream_hz_1mbaud {rate:.1f} Hz")
        print(f"BENCH telehand.cpu_idle_pct {st.idle_permille / 10:.1f} % (scan 1 kHz, SLIDERS 1 kHz, twin off)")
        print(f"BENCH telehand.scan_overruns {st.loop_overruns} scans")

        # Twin on at its default rate; the host stream at SLIDERS_TWIN_HZ.
        if args.sliders_twin_hz is not None:
            dev.set_param("SLIDERS_TWIN_HZ", args.sliders_twin_hz)
        dev.set_mode(m.Mode.TWIN)
        wait_sim(sim, 1_200_000)
        st = dev.stats()
        twin = dev.stats(m.Port.TWIN)
        print(
            f"BENCH telehand.cpu_idle_pct_twin {st.idle_permille / 10:.1f} % "
            f"(twin {dev.get_param('TWIN_HZ')} Hz + SLIDERS {dev.get_param('SLIDERS_TWIN_HZ')} Hz)"
        )
        print(f"BENCH telehand.twin_tx_dropped {twin.tx_dropped} frames")

        for moving in (False, True):
            p99, median, worst, n = step_latency(sim, trace, args.steps, others_moving=moving)
            tag = "_others_moving" if moving else ""
            print(f"BENCH telehand.latency_p99_ms{tag} {p99:.3f} ms ({n} steps on slider 0)")
            print(f"BENCH telehand.latency_median_ms{tag} {median:.3f} ms")
            print(f"BENCH telehand.latency_max_ms{tag} {worst:.3f} ms")

        # 115200 baud: stored, applied at the next boot (a fresh simulator on the same EEPROM).
        dev.set_mode(m.Mode.IDLE)
        dev.set_param("HOST_BAUD", 115200)
        dev.store_config()
    with VirtualTeleHand(mode="fast", eeprom=tmp / "eeprom.bin") as sim, Device(sim.uart0, timeout=2.0) as dev:
        assert dev.get_param("HOST_BAUD") == 115200
        rate_115k, _ = sliders_rate(dev, sim, args.seconds)
        print(f"BENCH telehand.stream_hz_115200 {rate_115k:.1f} Hz (frames beyond the link are dropped and counted)")
    with VirtualTeleHand(mode="realtime", eeprom=tmp / "eeprom2.bin") as sim, Device(sim.uart0) as dev:
        dev.set_param("TWIN_ENABLE", 0)
        dev.set_param("SLIDERS_HZ", 1000)
        pct = process_cpu_pct(sim.pid, args.seconds)
        print(f"BENCH telehand.sim_host_cpu_pct {pct:.0f} % of a host core (realtime, SLIDERS 1 kHz read by the host)")


if __name__ == "__main__":
    main()
