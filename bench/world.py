"""MuJoCo world figures (tilde_sdk.world): the in-hand camera's frame rate and the physics'
speed against the wall clock, on this machine's CPU.

Prints `BENCH <name> <value> <unit>` lines. Needs the `world` extra (mujoco).

- world.render_fps: 240x320 RGB frames per second from the in-hand camera (MUJOCO_GL, default
  egl), Block Slide scene with the finger legs drawn, the world stepping 1/30 s between frames
  (not counted).
- world.physics_realtime_factor: simulated seconds per wall second while two fingertips push the
  block across the table (contacts active), 20 ms control steps at 1 kHz physics.
- world.step_us: wall time of one 20 ms control step (50 Hz), same scenario.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from tilde_sdk.world import BlockSlide, InHandCamera, World


def push_joints(w: World, x: float) -> np.ndarray:
    tips = w.kinematics.home()
    tips[0] = (x, 10.0, -52.0)
    tips[3] = (x, -10.0, -52.0)
    return w.kinematics.ik(tips)


def push_cycle(w: World, dt: float, steps: int) -> None:
    """Fingers 0 and 3 sweep -28 -> -8 mm in x (pushing the block) and back, repeatedly."""
    task = w.task
    assert isinstance(task, BlockSlide)
    xs = np.concatenate([np.linspace(-28.0, -8.0, 60), np.linspace(-8.0, -28.0, 20)])
    for k in range(steps):
        if k % len(xs) == 0:
            task.place_block((0.0, 0.0), 0.0)
        w.set_joints(push_joints(w, float(xs[k % len(xs)])))
        w.step(dt)


def bench_physics(seconds: float) -> None:
    w = World(BlockSlide())
    dt = 0.02
    push_cycle(w, dt, 20)  # warm up
    steps = round(seconds / dt)
    t0 = time.perf_counter()
    push_cycle(w, dt, steps)
    wall = time.perf_counter() - t0
    print(f"BENCH world.physics_realtime_factor {steps * dt / wall:.1f} x (1 kHz physics, 50 Hz control, block push)")
    print(f"BENCH world.step_us {wall / steps * 1e6:.0f} us per 20 ms control step")


def bench_render(frames: int) -> None:
    w = World(BlockSlide())
    cam = InHandCamera(w)
    try:
        cam.render()  # context and buffers
        total = 0.0
        for k in range(frames):
            w.set_joints(push_joints(w, -28.0 + 20.0 * (k % 30) / 30.0))
            w.step(1.0 / 30.0)
            t0 = time.perf_counter()
            img = cam.render()
            total += time.perf_counter() - t0
        h, wd = img.shape[:2]
        gl = os.environ.get("MUJOCO_GL", "")
        print(f"BENCH world.render_fps {frames / total:.1f} fps ({h}x{wd} RGB, MUJOCO_GL={gl}, in-hand camera)")
    finally:
        cam.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated seconds for the physics figure")
    ap.add_argument("--frames", type=int, default=300, help="frames for the render figure")
    args = ap.parse_args()
    bench_render(args.frames)
    bench_physics(args.seconds)


if __name__ == "__main__":
    main()
