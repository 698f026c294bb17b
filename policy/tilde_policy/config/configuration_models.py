"""Model configurations: frozen dataclasses validated on construction.

Defaults follow the paper's recipe (reference-system.md) and Chi et al.'s Diffusion Policy
(learning-and-teleop-reference.md). ``cameras=()`` gives the state-only variant.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

_BETA_SCHEDULES = ("squaredcos_cap_v2", "linear")
_POOLS = ("spatial_softmax", "avg")
_STEMS = ("imagenet", "small")  # models/resnet.py STEMS
_PREDICTION_TYPES = ("epsilon", "sample")


def _positive_int(name: str, value: object) -> None:
    if not isinstance(value, int) or isinstance(value, bool) or value < 1:
        raise ValueError(f"{name} must be a positive int, got {value!r}")


def _int_tuple(name: str, value: object, *, length: int | None = None) -> tuple[int, ...]:
    if not isinstance(value, tuple) or not value:
        raise ValueError(f"{name} must be a non-empty tuple of positive ints, got {value!r}")
    if length is not None and len(value) != length:
        raise ValueError(f"{name} must have length {length}, got {value!r}")
    for v in value:
        if not isinstance(v, int) or isinstance(v, bool) or v < 1:
            raise ValueError(f"{name} must contain positive ints only, got {value!r}")
    return value


def resnet_group_count(channels: int) -> int:
    """GroupNorm groups for a ResNet stage: C/16 (at least 1), as in Chi et al."""
    return max(1, channels // 16)


@dataclass(frozen=True)
class PolicyConfig:
    """Fields shared by every policy: observation/action layout and the vision encoder."""

    cameras: tuple[str, ...] = ("in_hand",)  # the SDK's name for the in-hand camera (sim/hand_camera.py)
    image_size: tuple[int, int] = (96, 128)  # (height, width) seen by the encoder
    state_dim: int = 12
    action_dim: int = 12
    n_obs_steps: int = 2
    horizon: int = 16
    n_action_steps: int = 8
    encoder_width: int = 64  # ResNet18 base channels (64 as in torchvision's resnet18)
    # Chi et al. replace ResNet's global average pool with a spatial softmax (keypoints' expected
    # x, y), which keeps where things are in the image; "avg" is the plain 8*width-d pool.
    pool: str = "spatial_softmax"
    num_keypoints: int = 32
    # "imagenet" (/32, the paper's) or "small" (/8: for low-resolution images, see models/resnet.py).
    encoder_stem: str = "imagenet"

    def __post_init__(self) -> None:
        if not isinstance(self.cameras, tuple):
            raise ValueError(f"cameras must be a tuple of names (empty for state-only), got {self.cameras!r}")
        for cam in self.cameras:
            if not isinstance(cam, str) or not cam or not cam.isidentifier():
                raise ValueError(f"camera names must be non-empty identifiers, got {cam!r}")
        if len(set(self.cameras)) != len(self.cameras):
            raise ValueError(f"camera names must be unique, got {self.cameras!r}")
        _int_tuple("image_size", self.image_size, length=2)
        if self.pool not in _POOLS:
            raise ValueError(f"pool must be one of {_POOLS}, got {self.pool!r}")
        if self.encoder_stem not in _STEMS:
            raise ValueError(f"encoder_stem must be one of {_STEMS}, got {self.encoder_stem!r}")
        for name in (
            "state_dim",
            "action_dim",
            "n_obs_steps",
            "horizon",
            "n_action_steps",
            "encoder_width",
            "num_keypoints",
        ):
            _positive_int(name, getattr(self, name))
        if self.n_action_steps > self.horizon:
            raise ValueError(f"n_action_steps ({self.n_action_steps}) must be <= horizon ({self.horizon})")
        if self.n_obs_steps > self.horizon:
            raise ValueError(f"n_obs_steps ({self.n_obs_steps}) must be <= horizon ({self.horizon})")
        for c in (self.encoder_width * m for m in (1, 2, 4, 8)):
            if c % resnet_group_count(c) != 0:
                raise ValueError(
                    f"encoder_width={self.encoder_width}: stage width {c} not divisible by its "
                    f"{resnet_group_count(c)} GroupNorm groups (use a power of two or a multiple of 16)"
                )

    @property
    def image_feature_dim(self) -> int:
        """Feature size of one camera: 2 * num_keypoints (spatial softmax), else the last stage's
        channels: 8 * encoder_width ("imagenet" stem) or 4 * encoder_width ("small")."""
        if self.pool == "spatial_softmax":
            return 2 * self.num_keypoints
        return (8 if self.encoder_stem == "imagenet" else 4) * self.encoder_width

    @property
    def obs_feature_dim(self) -> int:
        """Size of the global condition: per-step camera features + state, over n_obs_steps."""
        return self.n_obs_steps * (len(self.cameras) * self.image_feature_dim + self.state_dim)


@dataclass(frozen=True)
class DiffusionConfig(PolicyConfig):
    down_dims: tuple[int, ...] = (256, 512, 1024)
    kernel_size: int = 5
    n_groups: int = 8
    step_embed_dim: int = 128
    num_train_timesteps: int = 100
    num_inference_steps: int = 10  # DDIM steps (DDPM always uses num_train_timesteps)
    use_ddpm: bool = False
    ddim_eta: float = 0.0
    beta_schedule: str = "squaredcos_cap_v2"
    beta_start: float = 1e-4  # only used by the "linear" schedule
    beta_end: float = 0.02
    clip_sample: bool = True
    clip_sample_range: float = 1.0
    prediction_type: str = "epsilon"

    def __post_init__(self) -> None:
        super().__post_init__()
        _int_tuple("down_dims", self.down_dims)
        for name in ("kernel_size", "n_groups", "step_embed_dim", "num_train_timesteps", "num_inference_steps"):
            _positive_int(name, getattr(self, name))
        if self.kernel_size % 2 != 1:
            raise ValueError(f"kernel_size must be odd, got {self.kernel_size}")
        if self.step_embed_dim % 2 != 0:
            raise ValueError(f"step_embed_dim must be even, got {self.step_embed_dim}")
        for d in self.down_dims:
            if d % self.n_groups != 0:
                raise ValueError(f"every down_dims entry must be divisible by n_groups={self.n_groups}, got {d}")
        factor = 2 ** (len(self.down_dims) - 1)
        if self.horizon % factor != 0:
            raise ValueError(
                f"horizon ({self.horizon}) must be divisible by 2**(len(down_dims)-1) = {factor} for the UNet"
            )
        if self.num_inference_steps > self.num_train_timesteps:
            raise ValueError(
                f"num_inference_steps ({self.num_inference_steps}) must be <= "
                f"num_train_timesteps ({self.num_train_timesteps})"
            )
        if self.beta_schedule not in _BETA_SCHEDULES:
            raise ValueError(f"beta_schedule must be one of {_BETA_SCHEDULES}, got {self.beta_schedule!r}")
        if not 0.0 < self.beta_start < self.beta_end < 1.0:
            raise ValueError(f"need 0 < beta_start < beta_end < 1, got {self.beta_start}, {self.beta_end}")
        if self.prediction_type not in _PREDICTION_TYPES:
            raise ValueError(f"prediction_type must be one of {_PREDICTION_TYPES}, got {self.prediction_type!r}")
        if not 0.0 <= self.ddim_eta <= 1.0:
            raise ValueError(f"ddim_eta must be in [0, 1], got {self.ddim_eta}")
        if not self.clip_sample_range > 0.0:
            raise ValueError(f"clip_sample_range must be > 0, got {self.clip_sample_range}")


@dataclass(frozen=True)
class ConsistencyConfig(DiffusionConfig):
    """A few-step policy distilled from a DiffusionConfig teacher (models/modeling_consistency.py).

    Every DiffusionConfig field is the teacher's (the network is the teacher's, initialised from its
    weights). `grid_steps` is the teacher's DDIM grid the student learns to jump along (train
    timesteps 0, k, ..., (grid_steps-1)k with k = num_train_timesteps // grid_steps; sampling starts
    at the top one, from pure noise, as the teacher's DDIM does); `num_inference_steps` is the
    student's sampling steps (1: one network pass per chunk). The consistency function is
    f(x, t) = c_skip(t) x + c_out(t) x0(x, t), c_skip = sd^2 / ((s t)^2 + sd^2),
    c_out = s t / sqrt((s t)^2 + sd^2), sd = `sigma_data`, s = `timestep_scaling` (LCM, Luo et al. 2023):
    f(x, 0) = x, and f is the network's x0 from the first grid step on.
    """

    num_inference_steps: int = 1
    grid_steps: int = 10
    sigma_data: float = 0.5
    timestep_scaling: float = 10.0
    target_ema: float = 0.95  # the distillation target: an EMA of the student (0: the student itself)

    def __post_init__(self) -> None:
        super().__post_init__()
        _positive_int("grid_steps", self.grid_steps)
        if not isinstance(self.target_ema, int | float) or not 0.0 <= self.target_ema < 1.0:
            raise ValueError(f"target_ema must be in [0, 1), got {self.target_ema!r}")
        if not 2 <= self.grid_steps <= self.num_train_timesteps:
            raise ValueError(
                f"grid_steps must be in [2, num_train_timesteps={self.num_train_timesteps}], got {self.grid_steps}"
            )
        if self.num_inference_steps > self.grid_steps:
            raise ValueError(
                f"num_inference_steps ({self.num_inference_steps}) must be <= grid_steps ({self.grid_steps})"
            )
        if self.use_ddpm:
            raise ValueError("a consistency policy samples by its own steps: use_ddpm must be False")
        for name in ("sigma_data", "timestep_scaling"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or isinstance(value, bool) or not value > 0:
                raise ValueError(f"{name} must be a number > 0, got {value!r}")

    @classmethod
    def from_teacher(cls, teacher: DiffusionConfig, **student: object) -> ConsistencyConfig:
        """The student of `teacher`: its settings, one sampling pass, its DDIM steps as the grid, then
        `student` (ConsistencyConfig's own fields, or any other to change)."""
        fields = {f.name: getattr(teacher, f.name) for f in dataclasses.fields(teacher)}
        fields.update(num_inference_steps=1, grid_steps=teacher.num_inference_steps, use_ddpm=False)
        return cls(**{**fields, **student})


@dataclass(frozen=True)
class BCConfig(PolicyConfig):
    """MLP behaviour cloning. Output is action_dim*horizon (the paper's 12*8 is horizon=8)."""

    hidden_dims: tuple[int, ...] = (1024, 1024, 512, 256)

    def __post_init__(self) -> None:
        super().__post_init__()
        _int_tuple("hidden_dims", self.hidden_dims)


@dataclass(frozen=True)
class IBCConfig(PolicyConfig):
    """Implicit BC: the same MLP scores (obs, action) -> energy; derivative-free inference."""

    hidden_dims: tuple[int, ...] = (1024, 1024, 512, 256)
    num_negatives: int = 256
    inference_samples: int = 1024
    inference_iterations: int = 3
    inference_noise_scale: float = 0.33
    noise_shrink: float = 0.5  # noise scale multiplier per iteration (halving)
    action_low: float = -1.0  # bounds of the normalised action space
    action_high: float = 1.0

    def __post_init__(self) -> None:
        super().__post_init__()
        _int_tuple("hidden_dims", self.hidden_dims)
        for name in ("num_negatives", "inference_samples", "inference_iterations"):
            _positive_int(name, getattr(self, name))
        if not self.inference_noise_scale > 0.0:
            raise ValueError(f"inference_noise_scale must be > 0, got {self.inference_noise_scale}")
        if not 0.0 < self.noise_shrink <= 1.0:
            raise ValueError(f"noise_shrink must be in (0, 1], got {self.noise_shrink}")
        if not self.action_low < self.action_high:
            raise ValueError(f"need action_low < action_high, got {self.action_low}, {self.action_high}")


ModelConfig = DiffusionConfig | ConsistencyConfig | BCConfig | IBCConfig

# The checkpoint's policy_type tag -> its config class (also the CLI's --policy choices).
POLICY_CONFIGS: dict[str, type[DiffusionConfig] | type[BCConfig] | type[IBCConfig]] = {
    "dp": DiffusionConfig,
    "cp": ConsistencyConfig,  # distilled from a "dp" checkpoint (tilde-policy distill), never trained alone
    "bc": BCConfig,
    "ibc": IBCConfig,
}
