"""`make demo`: the main job on the virtual rig, no hardware needed.

Today the rig is the virtual TeleHand: the real Mega image in simavr. A scripted
operator moves the 12 sliders; the SDK handshakes, streams SLIDERS, turns twin mode
on and reads the SET_TARGETS frames the TeleHand forwards on its twin UART. The
virtual DeltaHand, recording and datasets join as their issues land.

    python -m tilde_sdk.demo [--seconds 3] [--mode realtime|fast]
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import serial

from .device import Device
from .protocol import StreamDecoder
from .protocol import messages as m
from .sim.telehand_sim import SLIDER_PINS, VirtualTeleHand, slider_mm_to_mv


def _operator(sim: VirtualTeleHand, start_us: int, seconds: float) -> None:
    """Schedules smooth slider motions: each slider a sine at its own rate, 2..18 mm."""
    step_us = 5_000
    for k in range(int(seconds * 1e6 / step_us)):
        t = k * step_us / 1e6
        for s in range(12):
            mm = 10.0 + 8.0 * math.sin(2 * math.pi * (0.3 + 0.1 * s) * t + s)
            sim.set_mv(SLIDER_PINS[s], slider_mm_to_mv(mm), at_us=start_us + k * step_us)


def _bar(um: int) -> str:
    n = max(0, min(20, round(um / 1000)))
    return "#" * n + "." * (20 - n)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="simulated seconds of operator motion per phase")
    ap.add_argument("--mode", choices=["realtime", "fast"], default="fast")
    args = ap.parse_args(argv)

    print("[1/4] starting the virtual TeleHand (the real ATmega2560 image in simavr) ...", flush=True)
    with VirtualTeleHand(mode=args.mode) as sim, Device(sim.uart0) as dev:
        info = dev.info
        assert info is not None
        print(
            f"      {m.BoardKind(info.board_kind).name} firmware {info.fw_major}.{info.fw_minor}.{info.fw_patch}, "
            f"protocol v{info.protocol_version}, schema 0x{info.schema_hash:08X} (matches this SDK)"
        )
        rtt = min(dev.ping()[0] for _ in range(8))
        print(f"      host UART {sim.uart0}, twin UART {sim.uart1}, best PING round trip {rtt * 1e3:.2f} ms")

        print(f"[2/4] scripted operator moves the sliders for {args.seconds:.1f} simulated s ...", flush=True)
        start = sim.time_us() + 20_000
        _operator(sim, start, 2 * args.seconds + 1.0)
        while sim.time_us() < start:
            time.sleep(0.01)
        first = dev.wait_for(m.Sliders, timeout=5.0)
        n0 = dev.link.streams["SLIDERS"].frames
        while sim.time_us() < start + args.seconds * 1e6:
            time.sleep(0.05)
        last = dev.wait_for(m.Sliders, timeout=5.0)
        n1 = dev.link.streams["SLIDERS"].frames
        span = (last.mcu_time_us - first.mcu_time_us) / 1e6
        print(f"      SLIDERS: {(n1 - n0) / span:.0f} frames per MCU second, {dev.link.lost} lost by sequence number")
        for j in range(12):
            print(f"      joint {j:2d} {last.joint_um[j] / 1000:6.2f} mm |{_bar(last.joint_um[j])}|")

        print("[3/4] twin mode: the TeleHand forwards SET_TARGETS on its twin UART ...", flush=True)
        twin = serial.serial_for_url(sim.uart1, baudrate=m.TWIN_BAUD, timeout=0.02)
        dec = StreamDecoder()
        dev.set_mode(m.Mode.TWIN)
        time.sleep(0.1)
        twin.reset_input_buffer()
        t0 = sim.time_us()
        frames = 0
        latest: m.SetTargets | None = None
        while sim.time_us() - t0 < args.seconds * 1e6:
            for p in dec.feed(twin.read(twin.in_waiting or 1)):
                if isinstance(p.message, m.SetTargets):
                    frames += 1
                    latest = p.message
        dt = (sim.time_us() - t0) / 1e6
        dev.set_mode(m.Mode.IDLE)
        twin.close()
        print(f"      twin: {frames / dt:.0f} SET_TARGETS per simulated second, {dec.counters.errors} decode errors")
        if latest is not None:
            print(f"      last targets (mm): {' '.join(f'{v / 1000:.2f}' for v in latest.target_um)}")

        print("[4/4] board statistics", flush=True)
        st = dev.stats()
        print(
            f"      scans {st.loop_hz} Hz, jitter {st.loop_jitter_us} us, idle {st.idle_permille / 10:.1f} %, "
            f"rx errors {st.err_crc + st.err_cobs + st.err_short + st.err_too_long}, tx dropped {st.tx_dropped}"
        )
        print(f"      simulator: {sim.stats().speed:.1f}x real time")
    print("demo OK")
    return 0


if __name__ == "__main__":
    sys.exit(main())
