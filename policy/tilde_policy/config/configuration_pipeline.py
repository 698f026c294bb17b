"""The main job's configuration (tilde_policy.pipeline): sizes of every stage, the compact policy's
shape, and the seeds and camera name the stages share. Validated here, used by the pipeline."""

from __future__ import annotations

from dataclasses import dataclass

from tilde_policy.config.configuration_reader import ReaderConfig
from tilde_sdk.world.tasks.block_slide import DEMO_NEAR_START_P
from tilde_sdk.world.tasks.registry import task_spec

CAMERA = "in_hand"
DEMO_SEED, EVAL_SEED = 0, 100_000  # evaluation resets never seen in the demonstrations


@dataclass(frozen=True)
class DemoConfig:
    """The pipeline's sizes. The defaults are the full run; the CI smoke test shrinks them."""

    n_demos: int = 50  # the issue allows <= 50
    train_steps: int = 3000
    n_eval: int = 30  # the issue asks >= 20; one checkpoint's 20-episode scores moved +-10 points; ~65 s more
    episode_time_s: float = 6.0  # the expert is done in 2-4 s (6 s at worst, world only)
    reset_time_s: float = 0.5  # the hand is home by then (the expert ends there); the next scene is set up in it
    # 10 s, not 7: the episodes that failed at 7 s were mostly still pushing, 4-6 mm out (three
    # checkpoints, 40 unseen resets without boards: 31->36, 36->38, 30->31/40 at 7->10 s; 14 s adds
    # one more). The paper's Block Slide demonstrations took ~17 s (docs/runs.md).
    eval_time_s: float = 10.0
    # An episode ends once it is done, held this long, as an operator presses "next" (LeRobot's right
    # arrow): a demonstration once the expert is home, an evaluation once the block is in the goal
    # with the hand home. None runs every episode to its time limit. The recorded tail still gives
    # "done, stay" windows (1 s: 10 steps at 10 Hz); the job records in ~280 s instead of ~327 and
    # evaluates in 137-160 s instead of ~160 (docs/runs.md).
    done_hold_s: float | None = 1.0
    # The main job's world task (tilde_sdk.world.tasks.registry; world_demo --task). The suite sets its
    # own (SuiteConfig.task) and does not read this.
    task: str = "block_slide"
    image_size: tuple[int, int] = (48, 64)  # (h, w) the encoder sees: ~1 mm per px at the block top
    # (h, w) stored in the main job's replay buffer, the encoder taking its centre crop of image_size
    # (None: image_size, no crop). The suite stores DirectConfig.image_size.
    frame_size: tuple[int, int] | None = None
    batch_size: int = 64
    lr: float = 1e-3
    n_videos: int = 3  # evaluation episodes written to the mp4
    n_episode_plots: int = 2  # demonstrations plotted (desired against actual, rates, mapping error)
    expert_modes: str = "any"  # BlockSlideExpertConfig.modes: "any" is the multimodal expert (docs/world.md)
    # The share of demonstrations that start with the block 4.5-8 mm short of the goal, the hand at
    # rest (BlockSlide.near_start_p): where a policy that stopped short ends up (docs/world.md).
    near_start_p: float = DEMO_NEAR_START_P
    keep_failed: bool = False  # train on the expert's failed demonstrations too (else set aside)
    seed: int = 0
    # The camera backbone starts from a scene reader trained on scenes posed from the demonstrations
    # (tilde_policy.reader; the recipe's), or from the one saved at encoder_init; None and None: from
    # scratch. Kept frozen unless freeze_encoder is False.
    reader: ReaderConfig | None = None
    encoder_init: str | None = None
    freeze_encoder: bool = True
    fast: bool = False  # TrainConfig.fast: the fused, channels-last, bf16-where-native training path
    # The compact DP: "sample" prediction learns in hundreds of steps; downsample 2 = 0.1 s steps.
    horizon: int = 16
    # One observation step, not DP's two: as good within the spread (two rig datasets trained both
    # ways, 40 unseen resets without boards: 33 and 37/40 with two, 37 and 30/40 with one) and half
    # the encoder and loader work, so training takes ~407 s instead of 519-638 s in the job; that
    # pays for the 30 evaluation episodes (docs/runs.md).
    n_obs_steps: int = 1
    # 1.2 s executed per chunk: every new chunk is a fresh draw between pushing on and going home, and
    # fewer draws stop short less often (one checkpoint, 40 board-less resets: 4 steps 18/40, 8 steps
    # 27/40, 12 steps 34/40, 15 steps 34/40; through the rig 8 steps 70 %, 12 steps 90 %; docs/runs.md).
    n_action_steps: int = 12
    # Training windows hold at least this many real actions after the observations (DataConfig's
    # n_action_steps): 12 adds windows padded with the hand at rest, which taught stopping (the same
    # dataset: 25/40 board-less, 70 % on the rig, against 33/40 and 90 % with 8).
    window_action_steps: int = 8
    downsample: int = 2
    encoder_width: int = 8
    num_keypoints: int = 16
    encoder_stem: str = "small"  # /8: the 48x64 image keeps a 6x8 map to localise the block on
    down_dims: tuple[int, ...] = (32, 64, 128)  # ~8 steps/s at batch 64 on the 2 idle cores
    num_inference_steps: int = 10
    mlp_dims: tuple[int, ...] = (512, 512, 256)  # BC and IBC (ablation only)

    @property
    def frames(self) -> tuple[int, int]:
        """The stored frames (h, w)."""
        return self.frame_size if self.frame_size is not None else self.image_size

    def __post_init__(self) -> None:
        task_spec(self.task)  # an unknown task fails here, with the known ones
        if self.frames[0] < self.image_size[0] or self.frames[1] < self.image_size[1]:
            raise ValueError(f"DemoConfig: frame_size {self.frames} is smaller than image_size {self.image_size}")
        if not 0.0 <= self.near_start_p <= 1.0:
            raise ValueError(f"DemoConfig.near_start_p must be in [0, 1], got {self.near_start_p}")
        if self.done_hold_s is not None and not 0.0 <= self.done_hold_s < self.episode_time_s:
            raise ValueError(
                f"DemoConfig.done_hold_s must be None or in [0, episode_time_s={self.episode_time_s}), "
                f"got {self.done_hold_s}"
            )
