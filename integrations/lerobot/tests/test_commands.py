"""LeRobot's own commands end to end on the virtual rig and the world (slow: `-m "not slow"` skips them).

lerobot-teleoperate (TeleHand to DeltaHand through the host), lerobot-record (two episodes, direct
twin, the world's in-hand camera), lerobot-train (diffusion, a few CPU steps), lerobot-eval (that
policy on the Block Slide env) and LeRobot's async inference (policy server + robot client driving
the virtual DeltaHand). Each runs as a user types it (docs/lerobot.md), in a subprocess.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from plugin_support import hand_joints_mm, pose, run_lerobot, tail

from lerobot_robot_tilde import JOINT_NAMES
from tilde_sdk.sim.rig import VirtualRig

pytestmark = pytest.mark.slow
TASK = "Slide the block into the green goal"
H, W, FPS = 48, 64, 10
DIFFUSION = [  # small enough for a few CPU steps; no ImageNet download (no network here)
    "--policy.type=diffusion",
    "--policy.pretrained_backbone_weights=null",
    "--policy.crop_shape=[40,56]",
    "--policy.n_obs_steps=2",
    "--policy.horizon=8",
    "--policy.n_action_steps=4",
    "--policy.num_inference_steps=4",
    "--policy.down_dims=[32,64]",
]


def train_args(policy: list[str], recording: Path, out: Path, steps: int) -> list[str]:
    return [
        *policy,
        f"--dataset.repo_id=local/{recording.name}",
        f"--dataset.root={recording}",
        "--dataset.video_backend=pyav",
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        "--batch_size=4",
        f"--steps={steps}",
        f"--save_freq={steps}",
        "--log_freq=1",
        "--num_workers=0",
        f"--output_dir={out}",
        "--wandb.enable=false",
    ]


@pytest.fixture(scope="module")
def work(private_env: Path) -> Path:
    out = private_env / "commands"
    out.mkdir(exist_ok=True)
    return out


@pytest.fixture(scope="module")
def recording(rig: VirtualRig, work: Path) -> Iterator[Path]:
    """Two 3 s episodes: direct twin (the host only records), the world's camera following the hand."""
    rig.operator.set_joints_mm(list(hand_joints_mm(rig) + 0.5))
    time.sleep(0.2)
    start = hand_joints_mm(rig)
    rig.operator.play(lambda t: list(start + 1.5 * np.sin(2 * np.pi * 0.4 * t)))
    root = work / "tilde_slide"
    run_lerobot(
        "lerobot-record",
        [
            "--robot.type=tilde_deltahand",
            f"--robot.port={rig.deltahand_port}",
            "--robot.camera=world:block_slide",
            f"--robot.camera_height={H}",
            f"--robot.camera_width={W}",
            "--robot.twin=direct",
            "--teleop.type=tilde_telehand",
            f"--teleop.port={rig.telehand_port}",
            f"--dataset.repo_id=local/{root.name}",
            f"--dataset.root={root}",
            "--dataset.no_stamp=true",
            f"--dataset.single_task={TASK}",
            f"--dataset.fps={FPS}",
            "--dataset.episode_time_s=3",
            "--dataset.reset_time_s=1",
            "--dataset.num_episodes=2",
            "--dataset.push_to_hub=false",
            "--dataset.rgb_encoder.vcodec=h264",
            "--play_sounds=false",
        ],
        log=work / "record.log",
    )
    rig.operator.pause()
    yield root


@pytest.fixture(scope="module")
def diffusion(recording: Path, work: Path) -> Path:
    out = work / "train_diffusion"
    run_lerobot("lerobot-train", train_args(DIFFUSION, recording, out, 4), log=work / "train.log")
    return out / "checkpoints" / "last" / "pretrained_model"


def test_teleoperate_telehand_to_deltahand(rig: VirtualRig, work: Path) -> None:
    want = pose(9.0, 2.0)
    rig.operator.set_joints_mm(want)
    out = run_lerobot(
        "lerobot-teleoperate",
        [
            "--robot.type=tilde_deltahand",
            f"--robot.port={rig.deltahand_port}",
            "--teleop.type=tilde_telehand",
            f"--teleop.port={rig.telehand_port}",
            "--fps=30",
            "--teleop_time_s=4",
        ],
        log=work / "teleoperate.log",
    )
    assert "Teleop loop time" in out
    # The hand went where the sliders are, joint by joint (the robot idles it at exit: it stays).
    np.testing.assert_allclose(hand_joints_mm(rig), want, atol=0.4)


def test_record_two_episodes_with_the_world_camera(recording: Path) -> None:
    from lerobot.datasets import LeRobotDataset

    ds = LeRobotDataset(f"local/{recording.name}", root=recording, video_backend="pyav")
    assert ds.num_episodes == 2 and ds.fps == FPS
    assert ds.meta.robot_type == "tilde_deltahand"
    feats = ds.meta.features
    assert feats["observation.state"]["names"] == list(JOINT_NAMES)
    assert feats["action"]["names"] == list(JOINT_NAMES)
    assert tuple(feats["observation.images.in_hand"]["shape"]) == (H, W, 3)
    assert feats["observation.images.in_hand"]["info"]["video.codec"] == "h264"
    assert 20 <= len(ds) <= 2 * 3 * FPS
    item = ds[len(ds) - 1]
    assert tuple(item["observation.images.in_hand"].shape) == (3, H, W) and item["task"] == TASK
    # Direct twin: the hand followed the sliders the host only read; the state tracks the action.
    state = np.stack([ds[i]["observation.state"].numpy() for i in range(len(ds))])
    action = np.stack([ds[i]["action"].numpy() for i in range(len(ds))])
    assert np.ptp(action, axis=0).min() > 1.0  # the sliders moved every joint
    assert np.abs(state[3:] - action[3:]).mean() < 0.6


def test_train_diffusion_on_the_recording(diffusion: Path, work: Path) -> None:
    cfg = json.loads((diffusion / "config.json").read_text())
    assert cfg["type"] == "diffusion"
    assert cfg["input_features"]["observation.images.in_hand"]["shape"] == [3, H, W]
    assert cfg["output_features"]["action"]["shape"] == [12]
    log = (work / "train.log").read_text()
    assert "End of training" in log and "loss:" in log


def test_eval_the_policy_on_block_slide(diffusion: Path, work: Path) -> None:
    out = work / "eval"
    run_lerobot(
        "lerobot-eval",
        [
            f"--policy.path={diffusion}",
            "--policy.device=cpu",
            "--env.type=tilde",
            "--env.task=block_slide",
            f"--env.observation_height={H}",
            f"--env.observation_width={W}",
            f"--env.fps={FPS}",
            "--env.episode_length=30",
            "--eval.n_episodes=2",
            "--eval.batch_size=1",
            f"--output_dir={out}",
        ],
        log=work / "eval.log",
    )
    info = json.loads((out / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 2
    assert 0.0 <= info["overall"]["pc_success"] <= 100.0
    assert len(info["overall"]["video_paths"]) == 2


def test_async_inference_drives_the_virtual_deltahand(rig: VirtualRig, recording: Path, work: Path) -> None:
    """ACT: LeRobot 0.6.1's policy server cannot run diffusion (test_async_server_and_diffusion)."""
    act = work / "train_act"
    policy = [
        "--policy.type=act",
        "--policy.pretrained_backbone_weights=null",
        "--policy.chunk_size=8",
        "--policy.n_action_steps=8",
        "--policy.dim_model=64",
        "--policy.dim_feedforward=128",
        "--policy.n_encoder_layers=1",
        "--policy.n_decoder_layers=1",
    ]
    run_lerobot("lerobot-train", train_args(policy, recording, act, 2), log=work / "train_act.log")
    port = 18000 + os.getpid() % 1000
    server = subprocess.Popen(
        [sys.executable, "-m", "lerobot.async_inference.policy_server", "--host=127.0.0.1", f"--port={port}",
         f"--fps={FPS}"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=dict(os.environ), cwd=work,  # its logs/
    )  # fmt: skip
    client_log = work / "async_client.log"
    try:
        time.sleep(5.0)
        before = rig.deltahand_sim.stats().host_rx
        with client_log.open("w") as f:
            client = subprocess.Popen(
                [sys.executable, "-m", "lerobot.async_inference.robot_client", "--robot.type=tilde_deltahand",
                 f"--robot.port={rig.deltahand_port}", "--robot.camera=world:block_slide",
                 f"--robot.camera_height={H}", f"--robot.camera_width={W}", f"--task={TASK}",
                 f"--server_address=127.0.0.1:{port}", "--policy_type=act",
                 f"--pretrained_name_or_path={act / 'checkpoints' / 'last' / 'pretrained_model'}",
                 "--policy_device=cpu", "--actions_per_chunk=8", "--chunk_size_threshold=0.5", f"--fps={FPS}"],
                stdout=f, stderr=subprocess.STDOUT, env=dict(os.environ), stdin=subprocess.DEVNULL, cwd=work,
            )  # fmt: skip
            deadline = time.monotonic() + 120
            while "Control loop thread starting" not in client_log.read_text() and time.monotonic() < deadline:
                assert client.poll() is None, tail(client_log.read_text())
                time.sleep(0.5)
            time.sleep(10.0)
            client.send_signal(signal.SIGINT)  # the client runs until interrupted
            client.wait(30)
    finally:
        server.send_signal(signal.SIGINT)
        try:
            server_out, _ = server.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            server.kill()
            server_out, _ = server.communicate()
        (work / "async_server.log").write_text(server_out)
    client_out = client_log.read_text()
    assert "Robot connected and ready" in client_out, tail(client_out)
    assert server_out.count("Action chunk #") >= 2, tail(server_out)
    # The client sent the policy's actions to the board (SET_TARGETS frames on its host link).
    assert rig.deltahand_sim.stats().host_rx - before > 20


def test_async_server_and_diffusion(diffusion: Path) -> None:
    """LeRobot 0.6.1's server hands diffusion one observation without the time axis, and diffusion's
    generate_actions asserts n_obs_steps: async inference cannot run a diffusion policy. Kept as a
    test: with a LeRobot that fixes it, it passes instead of xfailing."""
    code = f"""
import pickle, time, numpy as np
from lerobot.async_inference.policy_server import PolicyServer
from lerobot.async_inference.configs import PolicyServerConfig
from lerobot.async_inference.helpers import RemotePolicyConfig, TimedObservation
from lerobot.transport import services_pb2
from lerobot.utils.feature_utils import hw_to_dataset_features
from lerobot_robot_tilde import JOINT_NAMES

pytest_plugins = ["plugin_support"]  # the shared fixtures (private_env, rig)
hw = {{**dict.fromkeys(JOINT_NAMES, float), "in_hand": ({H}, {W}, 3)}}
feats = hw_to_dataset_features(hw, "observation", use_video=False)
srv = PolicyServer(PolicyServerConfig(host="127.0.0.1", port=1))
class Ctx:
    def peer(self): return "test"
cfg = RemotePolicyConfig("diffusion", {str(diffusion)!r}, feats, 4, "cpu")
srv.SendPolicyInstructions(services_pb2.PolicySetup(data=pickle.dumps(cfg)), Ctx())
raw = {{**dict.fromkeys(JOINT_NAMES, 10.0), "in_hand": np.zeros(({H}, {W}, 3), np.uint8), "task": "t"}}
srv._predict_action_chunk(TimedObservation(timestamp=time.time(), observation=raw, timestep=0))
"""
    # cwd: LeRobot's server writes a logs/ folder where it runs
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=dict(os.environ), cwd=diffusion.parent
    )
    if proc.returncode != 0 and "assert n_obs_steps == self.config.n_obs_steps" in proc.stderr:
        pytest.xfail("LeRobot 0.6.1's async server cannot run diffusion (n_obs_steps assertion)")
    assert proc.returncode == 0, tail(proc.stderr)
