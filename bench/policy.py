"""Policy figures, each printed with its configuration. Run with `make bench B=policy`.

- policy.infer_ms_paper: one action chunk at the paper's configuration: one in-hand
  camera at 216x288 (the crop of 240x320), ResNet18-GroupNorm at full width, the full
  UNet (down dims 512, 1024, 2048), 2 observation steps, horizon 16; with DDIM-10 and
  with DDPM-100. Batch 1, fp32, on this machine's CPU (or CUDA with --device cuda).
- policy.infer_ms_compact: the compact configuration the CPU runner uses: 96x128
  images, ResNet18-GN at a quarter width (spatial softmax, 32 keypoints), UNet down dims
  32, 64, 128 (2.3 M parameters; the vision closed-loop test learns with these), DDIM-10.
  Target <= 50 ms on the 2-core CPU (20 Hz).
- policy.train_samples_per_s: training samples per second (forward, backward, AdamW
  step) for both configurations, on random data of the right shapes.
- policy.infer_ms_<config>_fewstep: one chunk from the few-step (consistency-distilled) policy
  of each configuration (the same networks, one pass, encoder included), eager and compiled
  (tilde_policy.models.compile: torch.compile with frozen weights); the figure is the faster,
  both are printed. Targets <= 10 ms compact, <= 250 ms paper. Also two passes.
- policy.runner_*: the compact policy (random weights: timing only) driving the virtual
  DeltaHand closed loop through tilde_policy.runner for 20 s, with the FK-drawn in-hand
  camera at 30 fps (240x320, resized to 108x144 and centre-cropped to 96x128): chunk
  latency from observation to actions, late chunks, stalls (the hand out of planned
  actions) and the send rate. Target: 0 stalls at 50 Hz sends.
  policy.runner_*_paper_fewstep: the same with the paper-size few-step policy (compiled;
  frames 240x320 centre-cropped to 216x288).
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from typing import cast

import torch

from tilde_policy.config.configuration_models import ConsistencyConfig, DiffusionConfig
from tilde_policy.models import ConsistencyPolicy, DiffusionPolicy, make_policy
from tilde_policy.models.base import Policy
from tilde_policy.models.compile import compile_for_inference

PAPER = DiffusionConfig(
    cameras=("in_hand",), image_size=(216, 288), encoder_width=64, down_dims=(512, 1024, 2048), num_inference_steps=10
)
COMPACT = DiffusionConfig(
    cameras=("in_hand",), image_size=(96, 128), encoder_width=16, down_dims=(32, 64, 128), num_inference_steps=10
)


def _obs(cfg: DiffusionConfig, batch: int, device: str) -> dict[str, torch.Tensor]:
    h, w = cfg.image_size
    obs = {"state": torch.rand(batch, cfg.n_obs_steps, cfg.state_dim, device=device) * 2 - 1}
    for cam in cfg.cameras:
        obs[f"img_{cam}"] = torch.rand(batch, cfg.n_obs_steps, 3, h, w, device=device)
    return obs


def _time(fn: Callable[[], object], reps: int, device: str) -> float:
    fn()  # warm-up
    times = []
    for _ in range(reps):
        if device == "cuda":
            torch.cuda.synchronize()
        t0 = time.perf_counter()
        fn()
        if device == "cuda":
            torch.cuda.synchronize()
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e3


def describe(cfg: DiffusionConfig, n_params: int) -> str:
    return (
        f"{len(cfg.cameras)} camera(s) {cfg.image_size[0]}x{cfg.image_size[1]}, encoder width {cfg.encoder_width}, "
        f"UNet {list(cfg.down_dims)}, {n_params / 1e6:.1f} M parameters"
    )


def bench_infer(name: str, cfg: DiffusionConfig, device: str, ddpm: bool, reps: int) -> None:
    policy = DiffusionPolicy(cfg).to(device).eval()
    n_params = sum(p.numel() for p in policy.parameters())
    obs = _obs(cfg, 1, device)
    with torch.inference_mode():
        ms = _time(lambda: policy.predict_action(obs), reps, device)
        steps = cfg.num_inference_steps
        print(f"BENCH policy.infer_ms_{name} {ms:.1f} ms DDIM-{steps} ({describe(cfg, n_params)}, {device})")
        if ddpm:
            ms = _time(lambda: policy.predict_action(obs, use_ddpm=True), max(1, reps // 5), device)
            print(f"BENCH policy.infer_ms_{name}_ddpm100 {ms:.1f} ms DDPM-{cfg.num_train_timesteps} ({device})")
    if not ddpm:  # the compact one compiles in seconds
        with torch.no_grad():
            compile_for_inference(policy)
            ms = _time(lambda: policy.predict_action(obs), reps, device)
        print(f"BENCH policy.infer_ms_{name}_compiled {ms:.1f} ms DDIM-{steps}, torch.compile, frozen weights")


def bench_infer_fewstep(name: str, cfg: DiffusionConfig, device: str, reps: int) -> None:
    policy = ConsistencyPolicy(ConsistencyConfig.from_teacher(cfg)).to(device).eval()
    obs = _obs(cfg, 1, device)
    with torch.no_grad():
        eager = _time(lambda: policy.predict_action(obs), reps, device)
        two = _time(lambda: policy.predict_action(obs, num_inference_steps=2), reps, device)
        t0 = time.perf_counter()
        compile_for_inference(policy)
        policy.predict_action(obs)
        compile_s = time.perf_counter() - t0
        compiled = _time(lambda: policy.predict_action(obs), reps, device)
    best, path = min((eager, "eager"), (compiled, "compiled"))
    print(
        f"BENCH policy.infer_ms_{name}_fewstep {best:.1f} ms 1 pass, {path} (eager {eager:.1f}, "
        f"compiled {compiled:.1f} after {compile_s:.0f} s compiling; 2 passes eager {two:.1f}; {device})"
    )


def bench_train(name: str, cfg: DiffusionConfig, device: str, batch: int, steps: int) -> None:
    policy = make_policy(cfg).to(device).train()
    opt = torch.optim.AdamW(policy.parameters(), lr=1e-4, betas=(0.95, 0.999), weight_decay=1e-6)
    data = {
        "obs": _obs(cfg, batch, device),
        "action": torch.rand(batch, cfg.horizon, cfg.action_dim, device=device) * 2 - 1,
    }

    def step() -> None:
        opt.zero_grad(set_to_none=True)
        loss = policy.compute_loss(data)  # type: ignore[arg-type]
        loss.backward()  # type: ignore[no-untyped-call]
        opt.step()

    ms = _time(step, steps, device)
    print(f"BENCH policy.train_samples_per_s_{name} {batch / (ms / 1e3):.1f} samples/s (batch {batch}, {device})")


def bench_train_speedup(cfg: DiffusionConfig, device: str, batch: int, steps: int) -> None:
    """The plain path and the fast path (TrainConfig.fast) in one run: the same initial weights and the
    same `steps` batches, each path timed over them after two warm-up steps; samples/s, the ratio and
    the final loss of each (the mean of the last three steps' losses)."""
    from tilde_policy.config.configuration_train import TrainConfig
    from tilde_policy.models.ema import EMAModel
    from tilde_policy.train import LossModule, fast_autocast, make_optimizer, to_channels_last

    torch.manual_seed(0)
    init = make_policy(cfg).state_dict()
    batches = [
        {
            "obs": _obs(cfg, batch, device),
            "action": torch.rand(batch, cfg.horizon, cfg.action_dim, device=device) * 2 - 1,
        }
        for _ in range(steps + 2)
    ]
    figures = {}
    for fast in (False, True):
        policy = make_policy(cfg).to(device)
        policy.load_state_dict(init)
        if fast:
            to_channels_last(policy)
        policy.train()
        tcfg = TrainConfig(steps=1, lr=1e-4, fast=fast)
        opt = make_optimizer(policy, tcfg)
        loss_of = LossModule(policy, fast_autocast(tcfg, torch.device(device)))
        ema = EMAModel(policy, foreach=fast)
        torch.manual_seed(1)  # the same diffusion noise for both paths
        losses, t0 = [], 0.0
        for i, data in enumerate(batches):
            if i == 2:
                if device == "cuda":
                    torch.cuda.synchronize()
                t0 = time.perf_counter()
            opt.zero_grad(set_to_none=True)
            loss = loss_of(data)
            loss.backward()
            opt.step()
            ema.step(policy)
            losses.append(float(loss.detach()))
        if device == "cuda":
            torch.cuda.synchronize()
        rate = steps * batch / (time.perf_counter() - t0)
        figures[fast] = (rate, sum(losses[-3:]) / 3)
    (plain, loss_p), (fast_r, loss_f) = figures[False], figures[True]
    bf16 = "on" if fast_autocast(TrainConfig(steps=1, fast=True), torch.device(device)) else "off (not native here)"
    print(
        f"BENCH policy.train_speedup_compact {fast_r / plain:.2f} x (fast {fast_r:.1f} / plain {plain:.1f} samples/s, "
        f"batch {batch}, {steps} steps; final loss fast {loss_f:.4f} / plain {loss_p:.4f}; fused AdamW, foreach EMA, "
        "channels-last encoder, "
        f"bf16 autocast {bf16}; {device})"
    )


def bench_runner(
    seconds: float, cfg: DiffusionConfig, policy: Policy, frame_size: tuple[int, int], suffix: str, label: str
) -> None:
    import numpy as np

    from tilde_policy.config.configuration_data import DataConfig
    from tilde_policy.data import Normalizer
    from tilde_policy.runner import LoadedPolicy, PolicyRunner, RunnerConfig, warm_up
    from tilde_sdk.clients.deltahand import DeltaHand
    from tilde_sdk.sim.deltahand_sim import VirtualDeltaHand
    from tilde_sdk.sim.hand_camera import hand_camera

    span = np.stack([np.full(12, 5.0, np.float32), np.full(12, 15.0, np.float32)])  # actions stay mid-stroke
    norm = Normalizer().fit({"state": span, "action": span})
    data = DataConfig(path="-", cameras=cfg.cameras, image_size=cfg.image_size)
    lp = LoadedPolicy.from_parts(policy, norm, data, rate_hz=20.0, frame_sizes={"in_hand": frame_size})
    warm_up(lp)
    with VirtualDeltaHand(mode="realtime") as sim, DeltaHand(sim.host) as hand, hand_camera(hand, fps=30.0) as cam:
        hand.position_mode()
        cam.wait_first(5.0)
        res = PolicyRunner(lp, hand, {"in_hand": cam}, RunnerConfig(control_hz=50.0)).run(duration_s=seconds)
    st = res.stats
    where = f"{label}, step {lp.step_s * 1e3:.0f} ms, {seconds:g} s, stop: {res.stop_reason}"
    print(
        f"BENCH policy.runner_latency_ms{suffix} {st.latency_ms_p50:.1f} p50 / {st.latency_ms_p95:.1f} p95 / "
        f"{st.latency_ms_max:.1f} max over {st.chunks} chunks ({where})"
    )
    print(
        f"BENCH policy.runner_stalls{suffix} {st.stalls} stalls, {st.stall_s * 1e3:.0f} ms held, "
        f"{st.late_chunks} late chunks, lead {st.lead_steps} steps"
    )
    print(f"BENCH policy.runner_send_hz{suffix} {st.send_hz:.1f} Hz (target 50), {st.clipped_sends} clipped")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    ap.add_argument("--reps", type=int, default=10)
    ap.add_argument("--only", choices=["compact", "paper", "fewstep", "runner"], default=None)
    ap.add_argument("--runner-seconds", type=float, default=20.0)
    args = ap.parse_args()
    print(f"# torch {torch.__version__}, {torch.get_num_threads()} CPU threads, device {args.device}")
    if args.only in (None, "compact"):
        bench_infer("compact", COMPACT, args.device, ddpm=False, reps=args.reps)
        bench_train("compact", COMPACT, args.device, batch=64, steps=3)
        bench_train_speedup(COMPACT, args.device, batch=64, steps=30)
    if args.only in (None, "paper"):
        bench_infer("paper", PAPER, args.device, ddpm=True, reps=max(2, args.reps // 5))
        bench_train("paper", PAPER, args.device, batch=8 if args.device == "cpu" else 64, steps=2)
    if args.only in (None, "fewstep"):
        bench_infer_fewstep("compact", COMPACT, args.device, reps=args.reps * 3)
        bench_infer_fewstep("paper", PAPER, args.device, reps=max(3, args.reps // 2))
    if args.only in (None, "runner") and args.device == "cpu":
        steps = COMPACT.num_inference_steps
        bench_runner(args.runner_seconds, COMPACT, make_policy(COMPACT), (108, 144), "", f"compact DP DDIM-{steps}")
        paper = compile_for_inference(ConsistencyPolicy(ConsistencyConfig.from_teacher(PAPER)))
        label = "paper-size few-step policy, 1 pass, compiled"
        bench_runner(args.runner_seconds, PAPER, cast(Policy, paper), (240, 320), "_paper_fewstep", label)


if __name__ == "__main__":
    main()
