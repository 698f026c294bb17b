"""DAgger: pause the policy (a key or a TeleHand gesture), hand the DeltaHand to the person
once the TeleHand matches it, record the correction tagged "dagger", give the hand back,
and build the corrections' replay buffer for `tilde-policy finetune`. See session.py."""

from tilde_policy.dagger.dataset import build_corrections, like_buffer
from tilde_policy.dagger.display import mismatch_table, status_view
from tilde_policy.dagger.session import (
    DAGGER_TAG,
    Correction,
    DaggerCamera,
    DaggerConfig,
    DaggerResult,
    DaggerSession,
    DaggerStatus,
    PolicySegment,
)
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
