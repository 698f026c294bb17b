"""A scene reader's training (tilde_policy.reader): how many labelled scenes are rendered, how the
encoder is trained to read them, and how they are drawn. Validated here, used by reader/."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ReaderConfig:
    # Issue 23: the policy's encoder trained on 40 demonstrations (tens of scenes) read Cap Twist's
    # target worse than a constant guess; on 20 000 rendered scenes it reads it within ~2-3 deg.
    n_scenes: int = 20_000
    n_test: int = 1_000  # held-out rendered scenes (another seed) the reader is scored on
    steps: int = 3000
    batch_size: int = 64
    lr: float = 1e-3
    weight_decay: float = 1e-6
    hidden: int = 128  # the regression head's width (dropped after training: only the encoder is kept)
    seed: int = 0
    # Each scene's fingers: a pose drawn from the demonstrations' joint states with this probability,
    # else the rest pose the episodes start from (where the policy decides how far to turn).
    pose_p: float = 0.7

    def __post_init__(self) -> None:
        if self.n_scenes < 1 or self.n_test < 1 or self.steps < 1 or self.batch_size < 1:
            raise ValueError(
                f"ReaderConfig: n_scenes, n_test, steps and batch_size must be >= 1, got "
                f"{self.n_scenes}, {self.n_test}, {self.steps}, {self.batch_size}"
            )
        if not self.lr > 0 or self.hidden < 1:
            raise ValueError(f"ReaderConfig: lr must be > 0 and hidden >= 1, got {self.lr}, {self.hidden}")
        if not 0.0 <= self.pose_p <= 1.0:
            raise ValueError(f"ReaderConfig.pose_p must be in [0, 1], got {self.pose_p}")
