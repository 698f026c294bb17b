"""Scene readers: the policy's image backbone pretrained to read a task's answer (Cap Twist's turn
still to go) from thousands of rendered, labelled scenes, for the policy's encoder to start from.
From the demonstrations alone (tens of scenes) the encoder did not learn to read it (issue 23)."""

from tilde_policy.reader.labels import LABELLERS, CapTwistRemaining, SceneLabel, labeller_for
from tilde_policy.reader.modeling_reader import SceneReader
from tilde_policy.reader.scenes import render_scenes
from tilde_policy.reader.train_reader import (
    ReaderResult,
    demo_poses,
    load_reader_backbone,
    start_from_reader,
    train_reader,
)

__all__ = [
    "LABELLERS",
    "CapTwistRemaining",
    "ReaderResult",
    "SceneLabel",
    "SceneReader",
    "demo_poses",
    "labeller_for",
    "load_reader_backbone",
    "render_scenes",
    "start_from_reader",
    "train_reader",
]
