"""tilde_sdk: script the DeltaHand and TeleHand over the Tilde protocol."""

__version__ = "0.1.0"
