"""Scene readers (tilde_policy.reader): labelled scenes from the world, a reader that learns to read
them, and a policy whose encoder starts from it."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from tilde_policy.config.configuration_models import DiffusionConfig
from tilde_policy.config.configuration_pipeline import DemoConfig
from tilde_policy.config.configuration_reader import ReaderConfig
from tilde_policy.config.configuration_recipes import Recipe
from tilde_policy.evaluation.direct import DirectConfig, record_direct
from tilde_policy.models.encoder import ObsEncoder
from tilde_policy.pipeline.train import policy_configs, train_policy
from tilde_policy.reader import (
    CapTwistRemaining,
    demo_poses,
    labeller_for,
    load_reader_backbone,
    render_scenes,
    train_reader,
)
from tilde_policy.runner import load_policy
from tilde_sdk.world import BlockSlide, World
from tilde_sdk.world.tasks.cap_twist import CapTwist
from tilde_sdk.world.tasks.registry import task_spec

SPEC = task_spec("cap_twist")
FRAMES = (48, 64)


@pytest.fixture(scope="module")
def cap_demos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("reader") / "cap_twist_n1.zarr"
    cfg = DirectConfig(episode_time_s=SPEC.episode_time_s, image_size=FRAMES)
    return record_direct(
        World(SPEC.demonstration_task()), SPEC.expert(), 1, 0, out, SPEC.rest(), cfg, keep_failed=True
    ).path


def _backbone(ckpt: Path) -> dict[str, torch.Tensor]:
    encoder = load_policy(ckpt).policy.encoder
    assert isinstance(encoder, ObsEncoder)
    state: dict[str, torch.Tensor] = encoder.backbones["in_hand"].state_dict()
    return state


def test_reader_config_checks_its_sizes() -> None:
    for bad in ({"n_scenes": 0}, {"steps": 0}, {"lr": 0.0}, {"pose_p": 1.5}, {"hidden": 0}):
        with pytest.raises(ValueError, match="ReaderConfig"):
            ReaderConfig(**bad)


def test_only_tasks_with_a_labeller_get_a_reader() -> None:
    assert isinstance(labeller_for(CapTwist()), CapTwistRemaining)
    with pytest.raises(ValueError, match=r"no scene reader for 'block_slide'.*cap_twist"):
        labeller_for(BlockSlide())


def test_scenes_are_labelled_with_the_turn_still_to_go(cap_demos: Path) -> None:
    poses = demo_poses(cap_demos)
    assert poses.shape[1] == 12 and np.ptp(poses, axis=0).max() > 1.0  # the expert's grips move the joints
    images, labels = render_scenes(SPEC, 12, 3, poses, FRAMES, ReaderConfig())
    assert images.shape == (12, *FRAMES, 3) and images.dtype == np.uint8 and labels.shape == (12, 1)
    assert len({im.tobytes() for im in images}) == 12  # every scene its own
    # The label is what the world says is left: drawn again from the same seed, scene by scene.
    world = World(SPEC.task(None))
    task = world.task
    assert isinstance(task, CapTwist)
    label, rng = CapTwistRemaining(), np.random.default_rng(0)
    world.reset(rng)
    got = label.draw(task, rng)[0]
    assert got == pytest.approx(math.degrees(task.target_rad - task.turned_rad()), abs=1e-4)
    assert labels.min() > -90.0 and labels.max() < 75.0 and labels.std() > 5.0


def test_a_reader_learns_to_read_the_scenes_and_a_policy_starts_from_it(cap_demos: Path, tmp_path: Path) -> None:
    demo = DemoConfig(task="cap_twist", image_size=FRAMES, train_steps=2, batch_size=4)
    policy_cfg = policy_configs(cap_demos, demo)[0]
    # Small enough for CI (~45 s): 3000 scenes and 1000 steps read to ~12 deg where a constant guess is
    # ~29 deg off (20 000 scenes and 3000 steps at 96x128: 2.7 deg, docs/results.md).
    cfg = ReaderConfig(n_scenes=3000, n_test=100, steps=1000, batch_size=32, lr=2e-3)
    lines: list[str] = []
    res = train_reader(SPEC, cap_demos, tmp_path / "reader.pt", cfg, policy_cfg, FRAMES, lines.append)
    _, held_out = render_scenes(SPEC, cfg.n_test, cfg.seed + 1_000_003, demo_poses(cap_demos), FRAMES, cfg)
    guess = float(held_out.std())  # the error of the best constant guess
    assert res.labels == ("remaining_deg",) and res.test_rmse[0] < 0.6 * guess, (res.test_rmse, guess)
    assert any("rmse" in line for line in lines)
    state = load_reader_backbone(res.path, policy_cfg)
    with pytest.raises(ValueError, match="trained for the encoder"):
        load_reader_backbone(res.path, replace(policy_cfg, num_keypoints=policy_cfg.num_keypoints * 2))
    # The policy's backbone starts from the reader's and, frozen, ends training as it started.
    for freeze in (True, False):
        out = tmp_path / f"policy_{freeze}"
        run = replace(demo, encoder_init=str(res.path), freeze_encoder=freeze, train_steps=3, lr=1e-2)
        ckpt, _ = train_policy(cap_demos, out, run, progress=False)
        backbone = _backbone(ckpt)
        same = all(torch.equal(backbone[k], v) for k, v in state.items())
        assert same is freeze


def test_a_recipe_with_a_reader_trains_one_before_the_policy(cap_demos: Path, tmp_path: Path) -> None:
    reader = ReaderConfig(n_scenes=20, n_test=5, steps=2, batch_size=4)
    recipe = Recipe("cap_twist", FRAMES, reader=reader)
    demo = replace(recipe.demo_config(DemoConfig()), train_steps=2, batch_size=4)
    assert demo.reader == reader
    ckpt, _ = train_policy(cap_demos, tmp_path, demo, progress=False)
    state = load_reader_backbone(tmp_path / "reader.pt", policy_configs(cap_demos, demo)[0])
    backbone = _backbone(ckpt)
    assert all(torch.equal(backbone[k], v) for k, v in state.items())  # frozen: as the reader left it
    assert isinstance(policy_configs(cap_demos, demo)[0], DiffusionConfig)
