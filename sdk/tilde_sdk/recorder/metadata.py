"""Metadata of boards and recordings as JSON-ready dicts, and the resume check."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from ..link.clock import ClockSync
from ..link.device import Device
from ..protocol import messages as m
from .episode_format import FORMAT_VERSION


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def clock_meta(clock: ClockSync) -> dict[str, Any]:
    """Enough to map mcu_time_us to host time again later: host = offset + rate * mcu."""
    return {
        "synced": clock.valid,
        "offset_s": clock.offset,
        "rate_s_per_us": clock.rate,
        "drift_ppm": _finite(clock.drift_ppm) if clock.valid else None,
        "best_rtt_s": _finite(clock.best_rtt),
    }


def link_meta(device: Device) -> dict[str, Any]:
    """The link's counters; the difference between start and stop is the episode's."""
    s = device.link_stats()
    return {
        "frames": s.frames,
        "lost": s.lost,
        "seq_restarts": s.seq_restarts,
        "decode_errors": s.decode_errors,
        "disconnects": s.disconnects,
        "reconnects": s.reconnects,
        "streams": {name: {"frames": st.frames, "lost": st.lost} for name, st in s.streams.items()},
    }


def board_meta(device: Device) -> dict[str, Any]:
    """Who the board is (from its INFO): firmware version and schema hash above all."""
    out: dict[str, Any] = {"port": device.port_name}
    info = device.info
    if info is None:
        out["info"] = None
        return out
    try:
        kind = m.BoardKind(info.board_kind).name
    except ValueError:
        kind = f"unknown({info.board_kind})"
    out.update(
        board_kind=kind,
        firmware=f"{info.fw_major}.{info.fw_minor}.{info.fw_patch}",
        protocol_version=info.protocol_version,
        schema_hash=f"0x{info.schema_hash:08X}",
        board_uid=bytes(info.board_uid).hex(),
        capabilities=info.capabilities,
        status=info.status,
        n_joints=info.n_joints,
    )
    return out


def manifest(task: str, boards: Mapping[str, Mapping[str, Any]], cameras: Sequence[str]) -> dict[str, Any]:
    """dataset.json: what every episode of a recording folder must share."""
    return {
        "format": "tilde-recording",
        "format_version": FORMAT_VERSION,
        "task": task,
        "boards": {
            role: {k: b.get(k) for k in ("board_kind", "protocol_version", "schema_hash")} for role, b in boards.items()
        },
        "cameras": sorted(cameras),
    }


def resume_mismatches(existing: Mapping[str, Any], wanted: Mapping[str, Any]) -> list[str]:
    """Every way a new session differs from the recording it would continue."""
    out: list[str] = []
    if existing.get("format_version") != wanted["format_version"]:
        out.append(f"format version {existing.get('format_version')} here, this SDK writes {wanted['format_version']}")
    if existing.get("task") != wanted["task"]:
        out.append(f"task is {existing.get('task')!r} here, the session's is {wanted['task']!r}")
    old_boards: Mapping[str, Any] = existing.get("boards", {})
    new_boards: Mapping[str, Any] = wanted["boards"]
    for role in sorted(set(old_boards) | set(new_boards)):
        old, new = old_boards.get(role), new_boards.get(role)
        if old is None or new is None:
            here, now = ("absent" if x is None else "present" for x in (old, new))
            out.append(f"{role}: {here} here, {now} in this session")
            continue
        for key in ("schema_hash", "protocol_version", "board_kind"):
            if old.get(key) != new.get(key):
                out.append(f"{role} {key} is {old.get(key)} here, the connected board has {new.get(key)}")
    if list(existing.get("cameras", [])) != list(wanted["cameras"]):
        out.append(f"cameras are {existing.get('cameras')} here, the session has {wanted['cameras']}")
    return out
