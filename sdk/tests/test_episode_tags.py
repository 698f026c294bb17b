"""Episode tags (e.g. "dagger" on a correction): EpisodeSettings -> meta.json -> the replay
buffer's per-episode attrs, and a build restricted to tagged episodes."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
import zarr

from tilde_sdk.dataset import BuildConfig, build_replay_buffer
from tilde_sdk.dataset.build import episode_tags
from tilde_sdk.link.device import Device
from tilde_sdk.recorder import EpisodeRecorder, EpisodeSettings, EpisodeSources, load_episode
from tilde_sdk.recorder.episode_format import episode_name
from tilde_sdk.sim import VirtualDeltaHand


def _record(dev: Device, root: Path, index: int, tags: tuple[str, ...]) -> Path:
    folder = root / episode_name(index)
    rec = EpisodeRecorder(folder, index, EpisodeSources(deltahand=dev), EpisodeSettings("tags", tags=tags))
    rec.start()
    assert load_episode(folder).meta["tags"] == list(tags)  # already in the first meta.json
    time.sleep(0.6)
    rec.stop(complete=True, end_reason="test")
    return folder


def test_tags_round_trip_through_meta_and_the_build(tmp_path: Path) -> None:
    root = tmp_path / "rec"
    with VirtualDeltaHand(mode="realtime") as hand, Device(hand.host, timeout=1.0) as dev:
        plain = _record(dev, root, 0, ())
        tagged = _record(dev, root, 1, ("dagger", "ckpt-3"))
    with load_episode(tagged) as ep:
        assert ep.complete and ep.meta["tags"] == ["dagger", "ckpt-3"]
        assert episode_tags(ep.meta) == ("dagger", "ckpt-3")
    with load_episode(plain) as ep:
        assert episode_tags(ep.meta) == ()
    assert episode_tags({}) == ()  # episodes recorded before tags existed

    every = build_replay_buffer(root, tmp_path / "all.zarr", BuildConfig(rate_hz=10.0))
    assert [e["tags"] for e in every.episodes] == [[], ["dagger", "ckpt-3"]]

    only = build_replay_buffer(root, tmp_path / "dagger.zarr", BuildConfig(rate_hz=10.0, tags="dagger"))
    assert [e["source"] for e in only.episodes] == [str(tagged)]
    assert only.skipped == [{"source": str(plain), "reason": "not tagged ['dagger']"}]
    attrs = zarr.open_group(str(tmp_path / "dagger.zarr"), mode="r").attrs["tilde"]
    assert isinstance(attrs, dict)
    assert attrs["episodes"][0]["tags"] == ["dagger", "ckpt-3"] and attrs["config"]["tags"] == "dagger"

    with pytest.raises(ValueError, match="no episode to build"):
        build_replay_buffer(root, tmp_path / "none.zarr", BuildConfig(rate_hz=10.0, tags=("dagger", "other")))


@pytest.mark.parametrize("bad", ["dagger", ("dagger", ""), (1,)])
def test_settings_refuse_bad_tags(bad: object) -> None:
    with pytest.raises(ValueError, match="tags must be"):
        EpisodeSettings("t", tags=bad)  # type: ignore[arg-type]
