"""The virtual TeleHand (firmware/sim/telehand_sim) against its probe image.

The probe, firmware/test/targets/avr/sim_probe.cpp, is a small plain avr-libc
program with a line protocol on both UARTs (see its header). These tests need

* telehand_sim from the native build: `make native` ($TILDE_TELEHAND_SIM overrides), and
* sim_probe.elf from the AVR tree: `make avr`, or
  `cmake -S . -B build/avr -G Ninja -DCMAKE_TOOLCHAIN_FILE=cmake/avr-gcc.cmake && ninja -C build/avr sim_probe`
  ($TILDE_SIM_PROBE_ELF overrides).

A missing one fails the tests; they never skip. All runs are lockstep (time moves
only on `run`), so the simulated-time checks are exact.
"""

from __future__ import annotations

import itertools
import os
import random
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tilde_sdk.paths import REPO_ROOT
from tilde_sdk.sim import SimError, VirtualTeleHand, find_binary

PROBE_ENV = "TILDE_SIM_PROBE_ELF"
DEFAULT_PROBE = REPO_ROOT / "build" / "avr" / "firmware" / "test" / "targets" / "avr" / "sim_probe.elf"
CYCLES_PER_US = 16
FRAME_CYCLES = 160  # 1 Mbaud 8N1: 10 bits of 16 cycles


def expected_code(mv: int) -> int:
    return round(mv * 1023 / 5000)


@pytest.fixture(scope="session")
def binary() -> Path:
    try:
        return find_binary()
    except FileNotFoundError as exc:
        pytest.fail(str(exc), pytrace=False)


@pytest.fixture(scope="session")
def probe_elf() -> Path:
    env = os.environ.get(PROBE_ENV)
    path = Path(env) if env else DEFAULT_PROBE
    if not path.is_file():
        how = f"${PROBE_ENV}" if env else "the default path"
        pytest.fail(
            f"sim_probe.elf not found at {path} ({how}). Build the AVR tree: `make avr`, or "
            "`cmake -S . -B build/avr -G Ninja -DCMAKE_TOOLCHAIN_FILE=cmake/avr-gcc.cmake && "
            f"ninja -C build/avr sim_probe` (or set {PROBE_ENV}).",
            pytrace=False,
        )
    return path


class Link:
    """One probe UART over its pty, stepped in lockstep."""

    def __init__(self, hand: VirtualTeleHand, uart: int) -> None:
        self.hand = hand
        self.port: Any = hand.open_serial(uart, timeout=0)
        self.buf = b""

    def poll(self) -> None:
        self.buf += self.port.read(1 << 20)

    def until(self, marker: bytes, *, step_us: int = 500, budget_us: int = 200_000) -> bytes:
        """Run until marker arrived; return everything up to and including it."""
        spent = 0
        while marker not in self.buf:
            if spent >= budget_us:
                raise AssertionError(f"no {marker!r} within {budget_us} us; got {self.buf[-200:]!r}")
            self.hand.run_us(step_us)
            spent += step_us
            time.sleep(0.001)  # the pty hands bytes over asynchronously
            self.poll()
        head, _, self.buf = self.buf.partition(marker)
        return head + marker

    def ask(self, command: bytes) -> str:
        """Send a command line, return its one-line reply."""
        self.port.write(command + b"\n")
        return self.until(b"\n").decode().strip()


@pytest.fixture
def hand(binary: Path, probe_elf: Path, tmp_path: Path) -> Iterator[VirtualTeleHand]:
    with VirtualTeleHand(
        probe_elf,
        binary=binary,
        mode="lockstep",
        eeprom=tmp_path / "eeprom.bin",
        trace=tmp_path / "trace.txt",
    ) as sim:
        yield sim
    assert sim.returncode == 0, f"telehand_sim exited with {sim.returncode}; log: {sim.log_path}"


def values(reply: str, tag: str) -> list[int]:
    fields = reply.split()
    assert fields[0] == tag, reply
    assert len(fields) == 17, reply
    return [int(v) for v in fields[1:]]


def check_codes(got: list[int], mv: list[int], shift: int = 0) -> None:
    for ch, (code, m) in enumerate(zip(got, mv, strict=True)):
        want = expected_code(m) >> shift
        assert abs(code - want) <= 1, f"A{ch}: {m} mV read {code}, want {want} +-1 (all: {got})"


def test_all_16_adc_channels_read_what_was_set(hand: VirtualTeleHand) -> None:
    u0, u1 = Link(hand, 0), Link(hand, 1)
    assert u0.until(b"\n") == b"BOOT 1\n"
    assert u1.until(b"\n") == b"BOOT 1\n"
    mv = [0, 5000, 1, 2499, 2500, 4999, 137, 3333, 1234, 4321, 777, 2222, 3999, 50, 4950, 1800]
    hand.set_all_mv(mv)
    # Timer-started, interrupt-driven scan that starts the next conversion before
    # it reads the finished one: only right if the channel and voltage are
    # latched when a conversion starts.
    check_codes(values(u0.ask(b"A"), "ADC"), mv)
    check_codes(values(u1.ask(b"A"), "ADC"), mv)
    check_codes(values(u0.ask(b"P"), "ADCP"), mv)  # polled, ADCL then ADCH
    check_codes(values(u0.ask(b"L"), "ADCH"), mv, shift=2)  # ADLAR, ADCH only

    # New values on both banks (A0..A7 and, through MUX5, A8..A15), one by one
    # and through the slider mapping (sliders 6..11 are A8..A13).
    mv = [5000 - v for v in mv]
    for ch, m in enumerate(mv):
        hand.set_mv(ch, m)
    hand.set_slider_mm(6, 20.0)
    hand.set_slider_mm(0, 10.0)
    mv[8], mv[0] = 5000, 2500
    assert hand.get_mv(8) == 5000
    check_codes(values(u1.ask(b"A"), "ADC"), mv)
    check_codes(values(u0.ask(b"P"), "ADCP"), mv)


def test_scheduled_voltage_change_lands_on_its_cycle(hand: VirtualTeleHand, tmp_path: Path) -> None:
    u0 = Link(hand, 0)
    u0.until(b"BOOT 1\n")
    hand.set_mv(9, 1000)
    at = hand.time_us() + 3000
    hand.set_mv(9, 4000, at_us=at)
    assert values(u0.ask(b"P"), "ADCP")[9] == 204  # before: 1000 mV
    while hand.time_us() < at:
        hand.run_us(500)
    assert values(u0.ask(b"P"), "ADCP")[9] == 819  # after: 4000 mV
    hand.command("time")  # flushes the trace
    events = [line.split() for line in (tmp_path / "trace.txt").read_text().splitlines()]
    change = [int(e[0]) for e in events if e[1:] == ["adc", "9", "4000"]]
    assert len(change) == 1
    assert at * CYCLES_PER_US <= change[0] <= at * CYCLES_PER_US + 8


def test_uart_echo_both_ports_lossless_at_1mbaud(hand: VirtualTeleHand, tmp_path: Path) -> None:
    links = [Link(hand, 0), Link(hand, 1)]
    for link in links:
        link.until(b"BOOT 1\n")
    rng = random.Random(2560)
    data = [bytes(rng.randrange(256) for _ in range(8192)) for _ in links]
    for link, d in zip(links, data, strict=True):
        assert link.ask(b"X%d" % len(d)) == "GO"
    start_us = hand.time_us()
    for link, d in zip(links, data, strict=True):
        link.port.write(d)
    for link, d in zip(links, data, strict=True):
        assert link.until(b"DONE\n", step_us=2000, budget_us=1_000_000) == d + b"DONE\n"
    elapsed_us = hand.time_us() - start_us
    stats = hand.stats()
    assert stats.drops == 0
    assert stats.uart0_rx >= len(data[0]) and stats.uart1_rx >= len(data[1])

    # Honest wire time: the stop bits reach the firmware one frame apart, never
    # faster, so 8 KiB takes at least 8192 frames.
    assert elapsed_us * CYCLES_PER_US >= len(data[0]) * FRAME_CYCLES
    for name in ("rx0", "rx1"):
        lines = (tmp_path / "trace.txt").read_text().splitlines()
        stamps = [int(line.split()[0]) for line in lines if line.split()[1] == name]
        gaps = [b - a for a, b in itertools.pairwise(stamps)]
        assert len(stamps) >= len(data[0]) and min(gaps) >= FRAME_CYCLES, (name, min(gaps))


def test_eeprom_persists_across_reset_and_restart(
    hand: VirtualTeleHand, binary: Path, probe_elf: Path, tmp_path: Path
) -> None:
    u0 = Link(hand, 0)
    u0.until(b"BOOT 1\n")  # missing file: erased EEPROM, counter starts at 1
    hand.reset()
    u0.until(b"BOOT 2\n")
    assert hand.eeprom_read(0, 2) == b"\x02\x00"

    hand.eeprom_write(100, b"\x5a\xa5")  # control -> firmware
    assert u0.ask(b"R101") == "EE 101 165"
    assert u0.ask(b"W200 7") == "OK"  # firmware -> control
    hand.run_us(5000)  # an EEPROM write takes 3.4 ms
    assert hand.eeprom_read(200, 1) == b"\x07"

    hand.reset()
    u0.until(b"BOOT 3\n")
    assert hand.eeprom_read(100, 2) == b"\x5a\xa5"
    assert hand.close() == 0
    image = (tmp_path / "eeprom.bin").read_bytes()
    assert len(image) == 4096 and image[:2] == b"\x03\x00" and image[200] == 7

    with VirtualTeleHand(probe_elf, binary=binary, mode="lockstep", eeprom=tmp_path / "eeprom.bin") as again:
        assert Link(again, 0).until(b"\n") == b"BOOT 4\n"
        again.eeprom_erase()
        again.reset()
        assert Link(again, 1).until(b"\n") == b"BOOT 1\n"


def test_lockstep_run_advances_time_exactly(hand: VirtualTeleHand) -> None:
    t0, c0 = hand.time()
    assert (t0, c0) == (0, 0)
    assert hand.run_us(12345) == 12345
    t, c = hand.time()
    assert t == 12345 and 12345 * CYCLES_PER_US <= c < 12345 * CYCLES_PER_US + 8
    for _ in range(100):
        hand.run_us(7)
    assert hand.time_us() == 12345 + 700
    time.sleep(0.2)  # no run, no time
    assert hand.time_us() == 12345 + 700
    assert hand.reset() == 12345 + 700  # a reset does not move the clock
    assert hand.run_us(1000) == 12345 + 700 + 1000


def test_control_errors_are_reported(hand: VirtualTeleHand) -> None:
    for bad in ("set 16 100", "set 0 9000", "set 0", "eeprom read 4095 2", "eeprom write 0 abc", "run x", "frobnicate"):
        with pytest.raises(SimError, match="err"):
            hand.command(bad)
    assert hand.time_us() == 0  # and the harness carries on
