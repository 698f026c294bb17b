"""The DeltaHand's geometry and kinematics (FK/IK of the linear-delta fingers): numbers only, no I/O.
May import: errors."""
