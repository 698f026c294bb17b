"""The typed clients of the two boards (DeltaHand, TeleHand) and the TeleHand's calibration flow.
May import: link, hand, protocol, errors."""
