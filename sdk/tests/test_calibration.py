"""The TeleHand calibration flow against the real TeleHand image in simavr: sliders swept
through sub-ranges (one of them reversed), the session's result saved to the board and
to a uid-keyed file, read back after a reset, and checked through the board's own
calibrated joint_um for the inversion and the index map."""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from pathlib import Path

import pytest

from tilde_sdk.clients.calibration import (
    CalibrationError,
    CalibrationSession,
    calibration_path,
    load_saved,
    restore,
    uid_hex,
)
from tilde_sdk.clients.telehand import Calibration, TeleHand
from tilde_sdk.protocol import messages as m
from tilde_sdk.sim.telehand_sim import SLIDER_PINS, VirtualTeleHand, slider_mm_to_mv

N = 12
LO = [2.0, 3.0, 1.0, 4.0, 2.5, 0.5, 3.5, 1.5, 2.0, 3.0, 1.0, 2.0]  # mm of slider travel
HI = [18.0, 17.0, 19.0, 16.0, 18.5, 19.5, 15.0, 18.0, 17.5, 19.0, 16.5, 18.0]
REVERSED = 4  # mounted backwards: its 0 mm end reads high
JOINT_MAP = (3, 0, 11, 5, 9, 1, 7, 10, 2, 8, 4, 6)  # not the board's default


def zero_end(s: int) -> float:
    return HI[s] if s == REVERSED else LO[s]


def far_end(s: int) -> float:
    return LO[s] if s == REVERSED else HI[s]


def at_fraction(s: int, f: float) -> float:
    """The slider position that is fraction `f` of the way from its 0 mm end."""
    return zero_end(s) + f * (far_end(s) - zero_end(s))


def set_sliders(sim: VirtualTeleHand, tele: TeleHand, mm: Sequence[float]) -> m.Sliders:
    """Moves the sliders and waits until the board's filtered readings have arrived there
    (a loaded host slows simavr down, so no fixed sleep)."""
    mv = [0] * 16
    for s, v in enumerate(mm):
        mv[SLIDER_PINS[s]] = slider_mm_to_mv(v)
    sim.set_all_mv(mv)

    def settled(f: m.Sliders) -> bool:
        return all(abs(r - v / 20 * 1023) <= 3 for r, v in zip(f.raw, mm, strict=True))

    return tele.wait_for(m.Sliders, settled, timeout=5.0)


def sweep(sim: VirtualTeleHand, tele: TeleHand, skip: Sequence[int] = ()) -> None:
    for f in (0.3, 0.7, 1.0, 0.5, 0.0):
        set_sliders(sim, tele, [zero_end(s) if s in skip else at_fraction(s, f) for s in range(N)])


@pytest.fixture
def sim(tmp_path: Path) -> Iterator[VirtualTeleHand]:
    with VirtualTeleHand(mode="realtime", eeprom=tmp_path / "tele.eeprom") as s:
        yield s


def joints_after(tele: TeleHand, sim: VirtualTeleHand, mm: Sequence[float]) -> list[float]:
    set_sliders(sim, tele, mm)
    return [v / 1000.0 for v in tele.wait_for(m.Sliders).joint_um]


def test_calibration_round_trips_through_the_board(sim: VirtualTeleHand, tmp_path: Path) -> None:
    with TeleHand(sim.uart0, timeout=2.0) as tele:
        set_sliders(sim, tele, [zero_end(s) for s in range(N)])
        session = CalibrationSession(tele)
        assert session.joint_map == m.PARAMS[int(m.ParamId.CAL_JOINT_MAP)].default
        session.joint_map = JOINT_MAP
        sweep(sim, tele)
        rows = session.update()
        assert [r.pin for r in rows] == list(SLIDER_PINS) and [r.joint for r in rows] == list(JOINT_MAP)
        assert all(r.range_ok for r in rows), [r.problem for r in rows]
        assert [r.slider for r in rows if r.inverted] == [REVERSED]
        for r in rows:
            assert r.raw_min == pytest.approx(min(LO[r.slider], HI[r.slider]) / 20 * 1023, abs=4)
            assert r.raw_max == pytest.approx(HI[r.slider] / 20 * 1023, abs=4)
            assert r.raw_now == pytest.approx(r.raw_start, abs=4)  # back at the 0 mm end
        cal = session.result()
        assert cal.invert == tuple(s == REVERSED for s in range(N)) and cal.joint_map == JOINT_MAP
        assert all(lo > r.raw_min and hi < r.raw_max for lo, hi, r in zip(cal.raw_min, cal.raw_max, rows, strict=True))
        path = session.save(tmp_path / "cal")
        session.close()
        uid = uid_hex(tele.info) if tele.info else ""
        assert path == calibration_path(uid, tmp_path / "cal")
        doc = json.loads(path.read_text())
        assert doc["board_uid"] == uid and Calibration.from_dict(doc["calibration"]) == cal
        assert load_saved(uid, tmp_path / "cal") == cal

        sim.reset()  # a power cycle: only the EEPROM survives
        tele.wait_for(m.Sliders, timeout=3.0)
        assert tele.calibration() == cal
        for f, want in ((0.0, 0.0), (0.25, 5.0), (0.5, 10.0), (1.0, 20.0)):
            got = joints_after(tele, sim, [at_fraction(s, f) for s in range(N)])
            for s in range(N):  # slider s appears at its mapped joint, inverted or not
                assert got[JOINT_MAP[s]] == pytest.approx(want, abs=0.35), (f, s, got)
        # Only the reversed slider off its 0 mm end: only its joint moves.
        mm = [zero_end(s) for s in range(N)]
        mm[REVERSED] = at_fraction(REVERSED, 0.25)
        got = joints_after(tele, sim, mm)
        assert got[JOINT_MAP[REVERSED]] == pytest.approx(5.0, abs=0.35)
        assert max(v for j, v in enumerate(got) if j != JOINT_MAP[REVERSED]) < 0.1

        tele.store_config(m.ConfigAction.DEFAULTS)
        tele.store_config(m.ConfigAction.SAVE)
        sim.reset()
        tele.wait_for(m.Sliders, timeout=3.0)
        assert tele.calibration() == Calibration.defaults()
        assert restore(tele, tmp_path / "cal") == cal
        assert tele.calibration() == cal


def test_a_bad_sweep_names_each_slider_and_its_problem(sim: VirtualTeleHand) -> None:
    parked = [zero_end(s) for s in range(N)]
    parked[2] = 10.0  # not parked at an end
    with TeleHand(sim.uart0, timeout=2.0) as tele:
        set_sliders(sim, tele, parked)
        tele.set_twin(True)
        session = CalibrationSession(tele)
        assert session.twin_was_enabled and not tele.twin_enabled()  # the sweep drives no hand
        sweep(sim, tele, skip=[7])  # slider 7 never moved
        rows = session.update()
        assert [r.slider for r in rows if not r.range_ok] == [2, 7]
        with pytest.raises(CalibrationError) as ei:
            session.result()
        assert len(ei.value.problems) == 2
        text = str(ei.value)
        assert "slider 2 (pin A2, joint 7): started at" in text and "park every slider" in text
        assert "slider 7 (pin A9, joint 2): range" in text and "under 256" in text
        before = tele.calibration()
        with pytest.raises(CalibrationError):
            session.save()
        assert tele.calibration() == before  # nothing written
        with pytest.raises(ValueError, match="permutation"):
            session.joint_map = [0] * N
        session.close()
