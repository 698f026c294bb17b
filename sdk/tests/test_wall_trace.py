"""`--trace-wall`: both simulators say when, on the host's clock, each simulated instant ran.
Checked against what the host itself saw: causality (a frame is read after it was sent, a
target is accepted after it was written), and the slices' own order."""

from __future__ import annotations

import itertools
import time
from pathlib import Path

import numpy as np
import pytest

from tilde_sdk.clients.deltahand import DeltaHand
from tilde_sdk.clients.telehand import TeleHand
from tilde_sdk.link.subscriptions import Received
from tilde_sdk.protocol import messages as m
from tilde_sdk.sim.deltahand_sim import VirtualDeltaHand
from tilde_sdk.sim.telehand_sim import VirtualTeleHand
from tilde_sdk.sim.wall_trace import WallMap, read_wall_map, uart_frames


def check_slices(wm: WallMap) -> None:
    assert len(wm) > 100
    assert np.all(np.diff(wm.start) > 0)
    assert np.all(wm.wall1 >= wm.wall0)
    assert np.all(wm.wall0[1:] >= wm.wall1[:-1])  # one slice after the other


def test_a_trace_without_wall_lines_is_an_error(tmp_path: Path) -> None:
    t = tmp_path / "t.trace"
    t.write_text("0 start board=x\n12 step 0\n")
    with pytest.raises(ValueError, match="--trace-wall"):
        read_wall_map(t)


def test_deltahand_targets_are_accepted_between_write_and_next_read(tmp_path: Path) -> None:
    trace = tmp_path / "hand.trace"
    sent: list[tuple[int, float, float]] = []  # seq, before the write, after it
    wall = ["--trace-wall"]
    with VirtualDeltaHand(mode="realtime", trace=trace, extra_args=wall) as sim, DeltaHand(sim.host) as hand:
        hand.position_mode()
        for k in range(40):
            t0 = time.monotonic()
            seq = hand.send(m.SetTargets((9000 + 10 * k,) * 12))
            sent.append((seq, t0, time.monotonic()))
            time.sleep(0.005)
        hand.ping()  # answered after every target before it was taken in
        t_end = time.monotonic()
    wm = read_wall_map(trace)
    check_slices(wm)
    accepted: dict[int, int] = {}
    for line in trace.read_text().splitlines():
        p = line.split()
        if len(p) == 4 and p[1:3] == ["targets", "host"]:
            accepted.setdefault(int(p[3]), int(p[0]))

    def ran(us: int) -> tuple[float, float]:  # the trace's whole us: that us's first and last ns
        lo, hi = wm.bounds(1000 * us), wm.bounds(1000 * us + 999)
        assert lo is not None and hi is not None
        return lo[0], hi[1]

    times = [ran(accepted[seq]) for seq, _, _ in sent]
    for (_, t0, _), (lo, hi) in zip(sent, times, strict=True):
        assert t0 <= hi and lo <= t_end  # ran after we began writing it, before we stopped
    assert all(b[1] >= a[0] for a, b in itertools.pairwise(times))  # a later write, accepted later
    # A slice or two wide, typically (one that a host pause fell into is wider).
    assert float(np.median([hi - lo for lo, hi in times])) < 0.001


def test_telehand_frames_leave_the_board_before_the_host_reads_them(tmp_path: Path) -> None:
    trace = tmp_path / "tele.trace"
    got: list[Received] = []
    wall = ["--trace-wall"]
    with (
        VirtualTeleHand(mode="realtime", eeprom=tmp_path / "e.bin", trace=trace, extra_args=wall) as sim,
        TeleHand(sim.uart0) as tele,
    ):
        tele.set_param("TWIN_ENABLE", 0)
        tele.set_param("SLIDERS_HZ", 500)
        tele.subscribe(m.Sliders, got.append)
        time.sleep(1.0)
    wm = read_wall_map(trace)
    check_slices(wm)
    sent = {p.message.mcu_time_us: c for c, p in uart_frames(trace) if isinstance(p.message, m.Sliders)}
    lat = []
    for rec in got:
        assert isinstance(rec.message, m.Sliders)
        cycle = sent[rec.message.mcu_time_us]  # every frame the host decoded is in the trace
        if cycle >= wm.start[-1]:
            continue  # sent in the last slice, whose end the trace never learns (a slow host reads it in time)
        b = wm.bounds(cycle)
        scan = wm.bounds(16 * rec.message.mcu_time_us)
        assert b is not None and scan is not None
        assert scan[0] <= b[0] <= rec.host_time  # scanned, then sent, then read
        lat.append(rec.host_time - b[0])
    assert len(lat) > 300
    assert float(np.median(lat)) < 0.005  # read within ms of leaving the board, as a pty allows
