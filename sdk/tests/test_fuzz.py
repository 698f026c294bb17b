"""The fuzz suite (tilde_sdk.tools.fuzz): its generator, and short runs against the virtual
DeltaHand (realtime) and the virtual TeleHand (fast). A run passes only if the board
kept its stream rate, answered every PING, never reported a target outside its limits
and its STATS counters moved exactly as the model of the bytes sent says."""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import pytest
from native_codec import NativeCodec

from tilde_sdk.link.device import Device
from tilde_sdk.protocol import StreamDecoder
from tilde_sdk.sim import VirtualDeltaHand, VirtualTeleHand, find_binary, find_deltahand_binary, find_elf
from tilde_sdk.tools.fuzz import COUNTERS, EXPECT, FuzzReport, _judge, classify, generate, run_fuzz


@pytest.fixture(autouse=True)
def registry_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("TILDE_REGISTRY_DIR", str(tmp_path / "registry"))


def test_every_kind_classifies_as_built_and_both_decoders_agree(native: NativeCodec) -> None:
    items = generate(17 * 20, seed=7, limits=[(1000, 19000)] * 12)
    kinds = Counter(it.kind for it in items)
    assert set(kinds) == set(EXPECT) and min(kinds.values()) == 20
    assert generate(17, seed=7) == generate(17, seed=7)  # a seed repeats a run
    assert generate(17, seed=7) != generate(17, seed=8)
    for it in items:
        assert it.data.endswith(b"\x00")
        outcomes, _ = classify(it.data)
        want = EXPECT[it.kind]
        if want is not None:
            assert outcomes == [want], (it.kind, it.data.hex(), outcomes)
        elif it.kind == "delimiters":
            assert outcomes == []
    stream = b"".join(it.data for it in items)
    py = StreamDecoder()
    py_frames = [(p.message.ID, p.seq, tuple(p.message.values())) for p in py.feed(stream)]
    with native.decoder() as dec:
        cpp_frames = [(f.msg_id, f.seq, f.values) for f in dec.feed(stream)]
        assert dec.counters() == py.counters.as_dict()
    assert py_frames == cpp_frames


def test_a_report_fails_loudly() -> None:
    r = FuzzReport("X", "p", 1, 1.0, 1.0, "JOINT_STATE", rate_before_hz=250.0, rate_during_hz=100.0)
    r.pings, r.ping_failures, r.limits, r.targets_checked = 10, 1, [(0, 1)] * 12, 5
    r.expected = dict.fromkeys(COUNTERS, 3)
    r.observed = {**r.expected, "crc": 2}
    _judge(r, 0.9)
    assert not r.ok
    text = "; ".join(r.failures)
    assert "fell to 100.0 Hz" in text and "1 of 10 PINGs" in text and "err_crc board 2 model 3" in text
    assert "FAIL" in r.render() and "<-" in r.render()


def check(r: FuzzReport) -> None:
    print("\n" + r.render())
    assert r.ok, r.failures
    assert r.exact and r.expected == r.observed
    assert r.items >= 100 and set(r.items_by_kind) == set(EXPECT)
    assert r.expected["crc"] > 10 and r.expected["cobs"] > 10 and r.expected["length"] > 0
    assert r.pings >= 10 and r.ping_failures == 0


@pytest.fixture
def deltahand(tmp_path: Path) -> Iterator[VirtualDeltaHand]:
    with VirtualDeltaHand(binary=find_deltahand_binary(), mode="realtime", seed=1, log=tmp_path / "d.log") as sim:
        yield sim


def test_fuzz_the_virtual_deltahand(deltahand: VirtualDeltaHand) -> None:
    with Device(deltahand.host, timeout=2.0) as dev:
        r = run_fuzz(dev, seconds=3.0, seed=1)
    check(r)
    assert r.limits is not None and r.targets_checked >= 500 and r.target_violations == 0
    assert r.items_by_kind["out_of_range_targets"] > 5 and r.bad_config_accepted == 0
    s = deltahand.stats()
    assert s.checker_violations == 0, s.checker_first  # the motor checker saw no bad command
    assert s.app_mode == "idle"  # put back as it was


@pytest.fixture
def telehand(tmp_path: Path) -> Iterator[VirtualTeleHand]:
    with VirtualTeleHand(
        binary=find_binary(), elf=find_elf(), mode="fast", eeprom=tmp_path / "e.bin", log=tmp_path / "t.log"
    ) as sim:
        yield sim


def test_fuzz_the_virtual_telehand(telehand: VirtualTeleHand) -> None:
    with Device(telehand.uart0, timeout=2.0) as dev:
        r = run_fuzz(dev, seconds=3.0, seed=2)
        assert dev.get_param("SLIDERS_HZ") == 1000  # configuration untouched
    check(r)
    assert r.stream == "SLIDERS" and r.limits is None
