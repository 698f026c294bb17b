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
- policy.runner_*: the compact policy (random weights: timing only) driving the virtual
  DeltaHand closed loop through tilde_policy.runner for 20 s, with the FK-drawn in-hand
  camera at 30 fps (240x320, resized to 108x144 and centre-cropped to 96x128): chunk
  latency from observation to actions, late chunks, stalls (the hand out of planned
  actions) and the send rate. Target: 0 stalls at 50 Hz sends.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import torch

from tilde_policy.config.configuration_models import DiffusionConfig
from tilde_policy.models import DiffusionPolicy, make_policy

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


def bench_runner(seconds: float) -> None:
    import numpy as np

    from tilde_policy.config.configuration_data import DataConfig
    from tilde_policy.data import Normalizer
    from tilde_policy.runner import LoadedPolicy, PolicyRunner, RunnerConfig
    from tilde_sdk.clients.deltahand import DeltaHand
    from tilde_sdk.sim.deltahand_sim import VirtualDeltaHand
    from tilde_sdk.sim.hand_camera import hand_camera

    cfg = COMPACT
    span = np.stack([np.full(12, 5.0, np.float32), np.full(12, 15.0, np.float32)])  # actions stay mid-stroke
    norm = Normalizer().fit({"state": span, "action": span})
    data = DataConfig(path="-", cameras=cfg.cameras, image_size=cfg.image_size)
    lp = LoadedPolicy.from_parts(make_policy(cfg), norm, data, rate_hz=20.0, frame_sizes={"in_hand": (108, 144)})
    with VirtualDeltaHand(mode="realtime") as sim, DeltaHand(sim.host) as hand, hand_camera(hand, fps=30.0) as cam:
        hand.position_mode()
        cam.wait_first(5.0)
        res = PolicyRunner(lp, hand, {"in_hand": cam}, RunnerConfig(control_hz=50.0)).run(duration_s=seconds)
    st = res.stats
    steps = cfg.num_inference_steps
    where = f"compact DP DDIM-{steps}, step {lp.step_s * 1e3:.0f} ms, {seconds:g} s, stop: {res.stop_reason}"
    print(
        f"BENCH policy.runner_latency_ms {st.latency_ms_p50:.1f} p50 / {st.latency_ms_p95:.1f} p95 / "
        f"{st.latency_ms_max:.1f} max over {st.chunks} chunks ({where})"
    )
    print(
        f"BENCH policy.runner_stalls {st.stalls} stalls, {st.stall_s * 1e3:.0f} ms held, {st.late_chunks} late chunks, "
        f"lead {st.lead_steps} steps"
    )
    print(f"BENCH policy.runner_send_hz {st.send_hz:.1f} Hz (target 50), {st.clipped_sends} clipped")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    ap.add_argument("--reps", type=int, default=10)
    ap.add_argument("--only", choices=["compact", "paper", "runner"], default=None)
    ap.add_argument("--runner-seconds", type=float, default=20.0)
    args = ap.parse_args()
    print(f"# torch {torch.__version__}, {torch.get_num_threads()} CPU threads, device {args.device}")
    if args.only in (None, "compact"):
        bench_infer("compact", COMPACT, args.device, ddpm=False, reps=args.reps)
        bench_train("compact", COMPACT, args.device, batch=64, steps=3)
    if args.only in (None, "paper"):
        bench_infer("paper", PAPER, args.device, ddpm=True, reps=max(2, args.reps // 5))
        bench_train("paper", PAPER, args.device, batch=8 if args.device == "cpu" else 64, steps=2)
    if args.only in (None, "runner") and args.device == "cpu":
        bench_runner(args.runner_seconds)


if __name__ == "__main__":
    main()
