"""DAgger: pause the policy (a key or a TeleHand gesture), hand the DeltaHand to the person
once the TeleHand matches it, record the correction tagged "dagger", give the hand back,
and build the corrections' replay buffer for `tilde-policy finetune`. See session.py (the phases),
correction.py (a correction's episode), results.py (statuses and the result), triggers.py (keys and the
TeleHand gesture), dataset.py (the corrections' replay buffer); the configuration is
tilde_policy.config.configuration_dagger."""

from tilde_policy.config.configuration_dagger import DAGGER_TAG, DaggerConfig
from tilde_policy.dagger.dataset import build_corrections, like_buffer
from tilde_policy.dagger.display import mismatch_table, status_view
from tilde_policy.dagger.results import Correction, DaggerResult, DaggerStatus, PolicySegment
from tilde_policy.dagger.session import DaggerCamera, DaggerSession
from tilde_policy.dagger.triggers import AnyTrigger, DaggerEvent, GestureTrigger, KeyTrigger, Phase, Trigger

__all__ = [
    "DAGGER_TAG",
    "AnyTrigger",
    "Correction",
    "DaggerCamera",
    "DaggerConfig",
    "DaggerEvent",
    "DaggerResult",
    "DaggerSession",
    "DaggerStatus",
    "GestureTrigger",
    "KeyTrigger",
    "Phase",
    "PolicySegment",
    "Trigger",
    "build_corrections",
    "like_buffer",
    "mismatch_table",
    "status_view",
]
