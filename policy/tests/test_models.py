"""Model tests: shapes, the noise scheduler's algebra, configs, and that the diffusion policy learns."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from torch import nn

from tilde_policy.config.configuration_models import BCConfig, DiffusionConfig, IBCConfig
from tilde_policy.models import (
    BCPolicy,
    ConditionalUnet1D,
    DiffusionPolicy,
    EMAModel,
    IBCPolicy,
    NoiseScheduler,
    ResNet18GN,
    make_policy,
)

torch.set_num_threads(2)

B, H, A, S = 2, 16, 12, 12
IMG = (32, 40)


def _obs(cameras: tuple[str, ...], b: int = B, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    obs = {"state": torch.rand(b, 2, S, generator=g) * 2 - 1}
    for cam in cameras:
        obs[f"img_{cam}"] = torch.rand(b, 2, 3, *IMG, generator=g)
    return obs


def _batch(cameras: tuple[str, ...]) -> dict[str, torch.Tensor | dict[str, torch.Tensor]]:
    return {"obs": _obs(cameras), "action": torch.rand(B, H, A) * 2 - 1}


KINDS = ("bc", "diffusion", "ibc")


def _small_config(kind: str, cams: tuple[str, ...]) -> DiffusionConfig | BCConfig | IBCConfig:
    """CPU-sized configs: 8-channel ResNet18, small UNet/MLPs."""
    if kind == "diffusion":
        return DiffusionConfig(cameras=cams, image_size=IMG, encoder_width=8, down_dims=(32, 64), step_embed_dim=32)
    if kind == "bc":
        return BCConfig(cameras=cams, image_size=IMG, encoder_width=8, hidden_dims=(64, 64))
    return IBCConfig(
        cameras=cams, image_size=IMG, encoder_width=8, hidden_dims=(64, 64), num_negatives=16, inference_samples=64
    )


# ---------------------------------------------------------------- building blocks


def test_resnet18_groupnorm_shapes_and_params() -> None:
    net = ResNet18GN(width=64)
    assert not any(isinstance(m, nn.modules.batchnorm._BatchNorm) for m in net.modules())
    norms = [m for m in net.modules() if isinstance(m, nn.GroupNorm)]
    assert len(norms) == 20  # stem + 4 stages x 2 blocks x 2 + 3 downsample norms
    assert all(m.num_groups == m.num_channels // 16 for m in norms)
    # Same parameter count as torchvision's resnet18 without its fc layer (GN affine == BN affine).
    assert sum(p.numel() for p in net.parameters()) == 11_176_512
    assert net(torch.rand(1, 3, 48, 64)).shape == (1, 512)
    small = ResNet18GN(width=8)
    assert small(torch.rand(3, 3, 40, 56)).shape == (3, 64)
    keyed = ResNet18GN(width=8, pool="spatial_softmax", num_keypoints=5)
    assert keyed(torch.rand(3, 3, 40, 56)).shape == (3, 10)


def test_small_stem_keeps_an_eighth_of_the_resolution() -> None:
    """The "small" stem: /8 overall (a 48x64 image leaves a 6x8 map, the imagenet stem 2x2), three
    stages, and the config's feature size follows it."""
    big, small = ResNet18GN(width=8), ResNet18GN(width=8, stem="small")
    x = torch.rand(2, 3, 48, 64)
    assert big.layers(big.stem(x)).shape[-2:] == (2, 2)
    assert small.layers(small.stem(x)).shape == (2, 32, 6, 8)
    assert small(x).shape == (2, 32)  # avg pool: the last stage's 4 * width channels
    cfg = DiffusionConfig(encoder_width=8, pool="avg", encoder_stem="small", down_dims=(16, 32))
    assert cfg.image_feature_dim == 32
    with pytest.raises(ValueError, match="encoder_stem"):
        DiffusionConfig(encoder_stem="tiny")
    with pytest.raises(ValueError, match="stem"):
        ResNet18GN(stem="tiny")


def test_spatial_softmax_finds_the_bright_spot() -> None:
    """The keypoint follows a hot pixel: its expected (x, y) is the pixel's place in [-1, 1]."""
    from tilde_policy.models.resnet import SpatialSoftmax

    ss = SpatialSoftmax(1, 1)
    with torch.no_grad():
        ss.keypoints.weight.fill_(1.0)
        assert ss.keypoints.bias is not None
        ss.keypoints.bias.zero_()
    x = torch.zeros(2, 1, 9, 11)
    x[0, 0, 0, 10] = 50.0  # top right
    x[1, 0, 4, 5] = 50.0  # centre
    out = ss(x)
    assert torch.allclose(out[0], torch.tensor([1.0, -1.0]), atol=1e-3)
    assert torch.allclose(out[1], torch.tensor([0.0, 0.0]), atol=1e-3)


@pytest.mark.parametrize("down_dims", [(32,), (32, 64), (16, 32, 64)])
def test_unet1d_output_shape_matches_input(down_dims: tuple[int, ...]) -> None:
    unet = ConditionalUnet1D(input_dim=A, global_cond_dim=20, down_dims=down_dims, step_embed_dim=16)
    x = torch.randn(3, H, A)
    out = unet(x, torch.tensor([0, 5, 99]), torch.randn(3, 20))
    assert out.shape == x.shape
    # The condition is used (FiLM): a different condition changes the output.
    assert not torch.allclose(out, unet(x, torch.tensor([0, 5, 99]), torch.randn(3, 20)))


def test_scheduler_schedule_is_monotone() -> None:
    s = NoiseScheduler(100, "squaredcos_cap_v2")
    ac = s.alphas_cumprod
    assert ac.shape == (100,)
    assert bool((ac[1:] < ac[:-1]).all()) and 0.99 < float(ac[0]) < 1.0 and float(ac[-1]) < 1e-3
    assert float(s.betas.max()) <= 0.999
    assert s.timesteps(10) == [90, 80, 70, 60, 50, 40, 30, 20, 10, 0]
    assert s.timesteps(100)[0] == 99 and s.timesteps(100)[-1] == 0


@pytest.mark.parametrize("ddpm", [False, True])
def test_sampling_with_perfect_noise_predictor_recovers_x0(ddpm: bool) -> None:
    s = NoiseScheduler(100)
    g = torch.Generator().manual_seed(0)
    x0 = torch.rand(4, H, A, generator=g) * 1.8 - 0.9
    eps = torch.randn(4, H, A, generator=g)
    steps = 100 if ddpm else 10
    ts = s.timesteps(steps)
    x = s.add_noise(x0, eps, torch.full((4,), ts[0]))
    ac = float(s.alphas_cumprod[ts[0]])
    assert torch.allclose(x, ac**0.5 * x0 + (1 - ac) ** 0.5 * eps)
    for t in ts:
        a = float(s.alphas_cumprod[t])
        perfect_eps = (x - a**0.5 * x0) / (1 - a) ** 0.5
        x = s.ddpm_step(perfect_eps, t, x, steps, generator=g) if ddpm else s.ddim_step(perfect_eps, t, x, steps)
    assert (x - x0).abs().max().item() < 1e-5
    # A wrong predictor does not recover x0 (the check above can fail).
    y = s.add_noise(x0, eps, torch.full((4,), ts[0]))
    for t in ts:
        y = s.ddim_step(torch.zeros_like(y), t, y, steps) if not ddpm else s.ddpm_step(torch.zeros_like(y), t, y, steps)
    assert (y - x0).abs().mean().item() > 0.1


def test_ema_decay_and_update() -> None:
    lin = nn.Linear(2, 2)
    ema = EMAModel(lin)
    assert ema.get_decay(0) == 0.0 and ema.get_decay(1) == 0.0
    assert ema.get_decay(2) == pytest.approx(1 - 2**-0.75)
    assert ema.get_decay(10**9) == 0.9999
    with torch.no_grad():
        lin.weight.fill_(1.0)
    ema.step(lin)  # decay 0: copy
    avg = ema.averaged_model
    assert isinstance(avg, nn.Linear)
    assert torch.equal(avg.weight, lin.weight)
    for _ in range(2):
        ema.step(lin)
    with torch.no_grad():
        lin.weight.fill_(3.0)
    ema.step(lin)  # optimisation_step 3 -> decay 1 - 3**-0.75
    d = 1 - 3**-0.75
    assert torch.allclose(avg.weight, torch.full((2, 2), d * 1.0 + (1 - d) * 3.0))
    assert not any(p.requires_grad for p in ema.averaged_model.parameters())


# ---------------------------------------------------------------- configs


def test_default_configs_follow_the_recipe() -> None:
    d = DiffusionConfig()
    assert (d.n_obs_steps, d.horizon, d.n_action_steps, d.state_dim, d.action_dim) == (2, 16, 8, 12, 12)
    assert (d.down_dims, d.kernel_size, d.n_groups, d.step_embed_dim) == ((256, 512, 1024), 5, 8, 128)
    assert (d.num_train_timesteps, d.num_inference_steps, d.beta_schedule, d.prediction_type) == (
        100,
        10,
        "squaredcos_cap_v2",
        "epsilon",
    )
    assert d.pool == "spatial_softmax" and d.image_feature_dim == 64 and d.obs_feature_dim == (64 + 12) * 2
    assert DiffusionConfig(pool="avg").image_feature_dim == 512
    i = IBCConfig()
    assert (i.num_negatives, i.inference_samples, i.inference_iterations, i.inference_noise_scale) == (
        256,
        1024,
        3,
        0.33,
    )
    # The paper's BC MLP: {in, 1024, 1024, 512, 256, 12*8} (horizon 8 gives its 12*8 outputs); in is the
    # encoder's (2*32 keypoints + 12) * 2 steps.
    bc = BCPolicy(BCConfig(horizon=8))
    linears = [m for m in bc.mlp if isinstance(m, nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linears] == [
        ((64 + 12) * 2, 1024),
        (1024, 1024),
        (1024, 512),
        (512, 256),
        (256, 96),
    ]
    with pytest.raises(dataclasses.FrozenInstanceError):
        d.horizon = 8  # type: ignore[misc]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"cameras": ["wrist"]}, "cameras must be a tuple"),
        ({"cameras": ("a", "a")}, "unique"),
        ({"cameras": ("a.b",)}, "identifiers"),
        ({"image_size": (96,)}, "image_size must have length 2"),
        ({"n_action_steps": 17}, "n_action_steps"),
        ({"horizon": 0}, "horizon must be a positive int"),
        ({"encoder_width": 56}, "encoder_width=56"),
        ({"down_dims": (30, 64)}, "divisible by n_groups"),
        ({"horizon": 18}, "divisible by 2"),
        ({"num_inference_steps": 101}, "num_inference_steps"),
        ({"beta_schedule": "cosine"}, "beta_schedule"),
        ({"prediction_type": "v"}, "prediction_type"),
        ({"kernel_size": 4}, "odd"),
    ],
)
def test_diffusion_config_rejects_bad_values(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        DiffusionConfig(**kwargs)  # type: ignore[arg-type]


def test_ibc_config_rejects_bad_values() -> None:
    with pytest.raises(ValueError, match="noise_shrink"):
        IBCConfig(noise_shrink=0.0)
    with pytest.raises(ValueError, match="num_negatives"):
        IBCConfig(num_negatives=0)
    with pytest.raises(ValueError, match="hidden_dims"):
        BCConfig(hidden_dims=())


# ---------------------------------------------------------------- policies


@pytest.mark.parametrize("cams", [("wrist",), ("wrist", "top"), ()], ids=["1cam", "2cam", "state_only"])
@pytest.mark.parametrize("kind", KINDS)
def test_policy_loss_and_predict_shapes(kind: str, cams: tuple[str, ...]) -> None:
    torch.manual_seed(0)
    policy = make_policy(_small_config(kind, cams))
    assert isinstance(policy, nn.Module)
    loss = policy.compute_loss(_batch(cams))
    assert loss.dim() == 0 and torch.isfinite(loss)
    torch.autograd.backward(loss)
    assert all(p.grad is not None for p in policy.parameters())
    action = policy.predict_action(_obs(cams), generator=torch.Generator().manual_seed(0))
    assert action.shape == (B, H, A) and torch.isfinite(action).all()


def test_policy_rejects_bad_inputs() -> None:
    policy = make_policy(_small_config("bc", ("wrist",)))
    with pytest.raises(KeyError, match="img_wrist"):
        policy.predict_action(_obs(()))
    bad = _batch(("wrist",))
    bad["action"] = torch.zeros(B, 8, A)
    with pytest.raises(ValueError, match="batch\\['action'\\]"):
        policy.compute_loss(bad)


def test_encoder_normalises_images_to_minus_one_one() -> None:
    policy = make_policy(_small_config("bc", ("wrist",)))
    assert isinstance(policy, BCPolicy)
    seen: list[torch.Tensor] = []
    backbone = policy.encoder.backbones["wrist"]
    backbone.register_forward_hook(lambda _m, inp, _out: seen.append(inp[0]))
    obs = _obs(("wrist",))
    obs["img_wrist"] = torch.zeros(B, 2, 3, *IMG)
    obs["img_wrist"][:, 1] = 1.0
    policy.predict_action(obs)
    assert seen[0].shape == (B * 2, 3, *IMG)
    assert seen[0].min().item() == -1.0 and seen[0].max().item() == 1.0


def test_diffusion_predict_action_options() -> None:
    policy = make_policy(_small_config("diffusion", ()))
    assert isinstance(policy, DiffusionPolicy)
    obs = _obs(())
    a1 = policy.predict_action(obs, generator=torch.Generator().manual_seed(3))
    a2 = policy.predict_action(obs, generator=torch.Generator().manual_seed(3))
    assert torch.equal(a1, a2)  # DDIM eta=0 with a seeded generator is reproducible
    assert policy.predict_action(obs, num_inference_steps=4).shape == (B, H, A)
    assert policy.predict_action(obs, use_ddpm=True).shape == (B, H, A)
    assert policy.predict_action(obs).abs().max().item() <= 1.0 + 1e-5  # clip_sample keeps x0 in range


def test_ibc_inference_stays_within_bounds() -> None:
    torch.manual_seed(0)
    policy = make_policy(IBCConfig(cameras=(), hidden_dims=(64, 64), inference_noise_scale=0.33))
    assert isinstance(policy, IBCPolicy)
    action = policy.predict_action(_obs((), b=3), generator=torch.Generator().manual_seed(0))
    assert action.shape == (3, H, A)
    assert action.min().item() >= -1.0 and action.max().item() <= 1.0
    assert action.abs().max().item() > 0.5  # not collapsed to zero


# ---------------------------------------------------------------- learning


def _synthetic_data(n: int = 8) -> tuple[torch.Tensor, torch.Tensor]:
    """n episodes' windows with a deterministic obs -> action map (state (n, 2, 12), action (n, 16, 12))."""
    g = torch.Generator().manual_seed(0)
    state = torch.rand(n, 2, S, generator=g) * 2 - 1
    t = torch.linspace(0, 1, H)[None, :, None]
    action = state[:, -1:, :] * (1 - t) + 0.8 * torch.sin(3 * state[:, :1, :]) * t
    return state, action.clamp(-1, 1)


def _train(policy: nn.Module, steps: int, lr: float, state: torch.Tensor, action: torch.Tensor) -> None:
    assert isinstance(policy, DiffusionPolicy | BCPolicy)
    batch: dict[str, torch.Tensor | dict[str, torch.Tensor]] = {
        "obs": {"state": state.repeat(8, 1, 1)},
        "action": action.repeat(8, 1, 1),
    }
    opt = torch.optim.Adam(policy.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
    for _ in range(steps):
        loss = policy.compute_loss(batch)
        opt.zero_grad()
        torch.autograd.backward(loss)
        opt.step()
        sched.step()


LEARN_TOL = 0.1  # mean abs error, normalised units


@pytest.fixture(scope="module")
def trained_diffusion() -> tuple[DiffusionPolicy, torch.Tensor, torch.Tensor]:
    torch.manual_seed(0)
    state, action = _synthetic_data()
    cfg = DiffusionConfig(cameras=(), down_dims=(64, 128), step_embed_dim=64)
    policy = DiffusionPolicy(cfg)
    _train(policy, 400, 2e-3, state, action)
    return policy, state, action


def _sample_mae(policy: DiffusionPolicy, state: torch.Tensor, action: torch.Tensor) -> float:
    pred = policy.predict_action({"state": state}, generator=torch.Generator().manual_seed(1), use_ddpm=True)
    return (pred - action).abs().mean().item()


def test_diffusion_policy_learns(trained_diffusion: tuple[DiffusionPolicy, torch.Tensor, torch.Tensor]) -> None:
    policy, state, action = trained_diffusion
    assert _sample_mae(policy, state, action) < LEARN_TOL


def test_diffusion_with_zero_denoiser_fails(
    trained_diffusion: tuple[DiffusionPolicy, torch.Tensor, torch.Tensor], monkeypatch: pytest.MonkeyPatch
) -> None:
    policy, state, action = trained_diffusion
    monkeypatch.setattr(policy.unet, "forward", lambda x, t, c: torch.zeros_like(x))
    mae = _sample_mae(policy, state, action)
    assert mae > 5 * LEARN_TOL  # far outside the tolerance the trained denoiser meets


def test_bc_fits_the_same_data() -> None:
    torch.manual_seed(0)
    state, action = _synthetic_data()
    policy = BCPolicy(BCConfig(cameras=(), hidden_dims=(128, 128)))
    _train(policy, 300, 2e-3, state, action)
    pred = policy.predict_action({"state": state})
    assert (pred - action).abs().mean().item() < 0.01
