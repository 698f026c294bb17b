"""A megabyte of mixed frames in ONE write to a virtual board's host pty (issue 21).

A client written from the docs wrote 225 KB at once to the virtual DeltaHand: the
board read the first 64 KB and then nothing for 40 s (the harness stopped watching a
port whose buffer was full and moved buffered bytes on only after some other event).
These tests write raw bytes with os.write, as such a client does (hil/host_flood.py
builds the flood and its expected counters), and compare with the simulators' own
rates: they run on the virtual boards only.

The link rate (firmware/sim/README.md, Serial links):
* DeltaHand: the simulator models no USB rate; the host link is as fast as the
  firmware reads it (128 bytes per main-loop pass, each byte charged CPU time, besides
  the pass's I2C and control work). Measured as the reference: the same bytes in
  100-frame writes to a lockstep board whose input never ran dry, on its own clock.
* TeleHand: its host UART at HOST_BAUD (read from the board), 10 bits a byte.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

from tilde_sdk.protocol import messages as m
from tilde_sdk.sim import VirtualDeltaHand, VirtualTeleHand

from .host_flood import (
    AFTER_TOKEN,
    Flood,
    HostClient,
    build_flood,
    enter_position,
    lockstep_advance,
    run_flood,
    run_reference,
    stats_delta,
)

MIN_RATIO = 0.9  # of the link rate
PING_AFTER_S = 0.1  # wall clock: both boards run in (or faster than) real time here


@pytest.fixture(autouse=True)
def virtual_only(request: pytest.FixtureRequest) -> None:
    for opt in ("--deltahand-port", "--telehand-port"):
        if request.config.getoption(opt):
            pytest.skip("compares with the simulator's own rates: virtual boards only")


def test_deltahand_reads_a_flood_in_one_write_at_the_link_rate(tmp_path: Path) -> None:
    flood: Flood = build_flood("deltahand")
    with VirtualDeltaHand(mode="lockstep", seed=3) as sim:
        client = HostClient(sim.host)
        try:
            enter_position(client, lockstep_advance(sim))
            ref = run_reference(sim, client, flood)
        finally:
            client.close()
    assert ref.min_queued > 0, "the reference ran dry: it would understate the link rate"

    with VirtualDeltaHand(mode="realtime", seed=3, log=tmp_path / "sim.log") as sim:
        client = HostClient(sim.host)
        try:
            enter_position(client, lambda: time.sleep(0.002))
            targets0 = int(sim.stats().raw["targets"])

            def progress() -> str:
                s = sim.stats().raw
                return f"the firmware read {s['host_rx']} bytes, {s['host_rx_queued']} wait in the harness"

            r = run_flood(client, flood, timeout_s=20.0, progress=progress)
            s = sim.stats().raw
        finally:
            client.close()
    print(f"\nlink rate {ref.rate_bytes_s / 1e3:.1f} KB/s (the reference, {ref.writes} writes); one write: "
          f"{r.rate_bytes_s / 1e3:.1f} KB/s; PING after it {r.ping_latency_s * 1e3:.2f} ms; {flood.describe()}")
    assert r.delta == r.want, "STATS counters differ from the flood's model"
    assert r.pongs == flood.items["ping"], "a PING in the flood went unanswered"
    assert r.replies["ConfigValue"] == flood.items["config_get"]
    assert int(s["targets"]) - targets0 == flood.items["set_targets"]
    assert int(s["host_rx_queued"]) == 0 and int(s["host_drops"]) == 0
    assert r.rate_bytes_s >= MIN_RATIO * ref.rate_bytes_s, (
        f"flood read at {r.rate_bytes_s:.0f} B/s, under {MIN_RATIO:.0%} of the link rate {ref.rate_bytes_s:.0f} B/s"
    )
    assert r.ping_latency_s <= PING_AFTER_S, f"PING after the flood answered in {r.ping_latency_s * 1e3:.1f} ms"


def test_telehand_takes_a_flood_in_one_write_at_the_uart_rate(tmp_path: Path) -> None:
    """The UART takes the flood at line rate and the link answers at once after it.
    The firmware cannot decode 1 Mbaud of input while it streams SLIDERS at 1 kHz, so
    most bytes are lost in its receive ring: every one must be counted (rx_lost)."""
    flood = build_flood("telehand")
    with VirtualTeleHand(mode="fast", eeprom=tmp_path / "eeprom.bin", log=tmp_path / "sim.log") as sim:
        client = HostClient(sim.uart0)
        try:
            client.wait("SLIDERS", lambda: client.received["Sliders"] > 0, 10.0)
            client.send(m.ConfigGet(param=int(m.ParamId.HOST_BAUD), index=0))
            client.wait("HOST_BAUD", lambda: len(client.config_values) > 0, 5.0)
            byte_rate = client.config_values[-1].value / 10  # 8N1
            before, _ = client.host_stats()
            s0 = sim.stats().raw
            os.write(client.fd, flood.data)  # returns once the harness has the last of it
            deadline = time.monotonic() + 60.0
            while True:
                s1 = sim.stats().raw
                if int(s1["uart0_rx"]) - int(s0["uart0_rx"]) >= len(flood.data):
                    break
                assert time.monotonic() < deadline, f"the UART took {s1['uart0_rx']} bytes in 60 s"
                time.sleep(0.01)
            rate = len(flood.data) / ((int(s1["sim_us"]) - int(s0["sim_us"])) / 1e6)
            os.write(client.fd, b"\x00")  # lost bytes may have eaten the flood's last delimiter
            t = time.monotonic()
            ping = b"\x00" + client.send(m.Ping(token=AFTER_TOKEN, host_time_us=0))
            latency = client.pong(AFTER_TOKEN, 2.0).wall - t
            fresh = sim.time_us() + 1_100_000  # the firmware refreshes STATS.rx_lost once a second
            while sim.time_us() < fresh:
                time.sleep(0.02)
            after, closing = client.host_stats()
        finally:
            client.close()
    d = stats_delta(before, after)
    print(f"\nUART {byte_rate / 1e3:.1f} KB/s; flood taken at {rate / 1e3:.1f} KB/s; PING after it "
          f"{latency * 1e3:.2f} ms; decoded {d['rx_bytes']} bytes, lost {d['rx_lost']}")
    assert rate >= MIN_RATIO * byte_rate, f"flood taken at {rate:.0f} B/s, the UART's rate {byte_rate:.0f} B/s"
    assert latency <= PING_AFTER_S, f"PING after the flood answered in {latency * 1e3:.1f} ms"
    sent = len(flood.data) + len(ping) + len(closing)  # the board counts a STATS_GET before it answers
    assert d["rx_bytes"] + d["rx_lost"] == sent, f"{sent} bytes sent, {d} counted"
