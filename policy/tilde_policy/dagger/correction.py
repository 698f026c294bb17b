"""A correction's episode: what its recorder is told (the streams' rates, the rig, the tags), and how it
is filed when it ends (the meta.json "dagger" entry; kept, or moved into discarded/)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from tilde_policy.config.configuration_dagger import DaggerConfig
from tilde_policy.dagger.results import Correction
from tilde_sdk.clients.deltahand import DeltaHand
from tilde_sdk.clients.telehand import TeleHand
from tilde_sdk.errors import TildeError
from tilde_sdk.recorder import EpisodeSettings, discard_episode
from tilde_sdk.recorder.episode_format import ACTIONS, JOINT_STATE, META_FILE, SLIDERS, camera_stream
from tilde_sdk.recorder.records import write_json_atomic


def correction_settings(
    cfg: DaggerConfig, policy_source: str, hand: DeltaHand, tele: TeleHand, camera_fps: Mapping[str, float]
) -> EpisodeSettings:
    """Asked after engage: relaying changes the TeleHand's stream rate. `camera_fps`: each camera's target."""
    rates: dict[str, float | None] = {ACTIONS.name: None}
    rates[JOINT_STATE.name] = _param_rate(hand, "STATE_HZ")
    twin = _param_rate(tele, "TWIN_ENABLE")
    rates[SLIDERS.name] = _param_rate(tele, "SLIDERS_TWIN_HZ" if twin else "SLIDERS_HZ")
    for name, fps in camera_fps.items():
        rates[camera_stream(name)] = fps
    rates.update(cfg.target_rates)
    rig = dict(cfg.rig) | {"teleop": cfg.mode, "policy": policy_source}
    return EpisodeSettings(cfg.task, rig, cfg.calibration, rates, cfg.min_rate_fraction, cfg.writer, cfg.tags)


def file_correction(
    c: Correction, meta: dict[str, Any], cfg: DaggerConfig, policy_source: str, mode: str, segment: int
) -> Correction:
    """Writes the "dagger" entry into the episode's meta.json (when it has one) and, unless kept,
    moves the episode into discarded/; returns the correction with where it now is."""
    if meta:
        meta["dagger"] = {
            "policy": policy_source,
            "mode": mode,
            "threshold_mm": cfg.threshold_mm,
            "hold_s": cfg.hold_s,
            "paused_host_time": c.paused_at,
            "matched_host_time": c.matched_at,
            "engaged_host_time": c.engaged_at,
            "released_host_time": c.released_at,
            "handover_s": c.handover_s,
            "engage_ramp_s": c.engage_ramp_s,
            "engage_initial_max_mm": c.engage_initial_mm,
            "policy_segment": segment,
            "ended_by": c.end_reason,
        }
        write_json_atomic(c.path / META_FILE, meta, fsync=True)
    if c.kept:
        return c
    return dataclasses.replace(c, path=discard_episode(c.path, "dagger discard"))


def _param_rate(device: TeleHand | DeltaHand, param: str) -> float | None:
    try:
        return float(device.get_param(param))
    except (TildeError, ValueError):
        return None
