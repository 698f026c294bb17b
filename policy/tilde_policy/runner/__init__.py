"""Closed-loop policy execution on the SDK (see runner.py for the timing rule).

lp = load_policy("runs/dp")
with DeltaHand(port) as hand, hand_camera(hand) as cam:
    hand.position_mode()
    result = PolicyRunner(lp, hand, {"in_hand": cam}, RunnerConfig(control_hz=50)).run(duration_s=10)
    print(result.stop_reason, result.stats)
"""

from tilde_policy.config.configuration_runner import RunnerConfig
from tilde_policy.runner.chunk import ActionChunk
from tilde_policy.runner.inference import InferenceWorker, infer_actions
from tilde_policy.runner.loaded import LoadedPolicy, load_policy, set_action_steps, warm_up
from tilde_policy.runner.observation import Observation, Stale, policy_input, take_observation
from tilde_policy.runner.runner import PolicyRunner, RunResult, open_log
from tilde_policy.runner.stats import RunStats

__all__ = [
    "ActionChunk",
    "InferenceWorker",
    "LoadedPolicy",
    "Observation",
    "PolicyRunner",
    "RunResult",
    "RunStats",
    "RunnerConfig",
    "Stale",
    "infer_actions",
    "load_policy",
    "open_log",
    "policy_input",
    "set_action_steps",
    "take_observation",
    "warm_up",
]
