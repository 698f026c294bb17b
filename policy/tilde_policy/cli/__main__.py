"""`python -m tilde_policy.cli ...` (and `torchrun -m tilde_policy.cli train ...`): `tilde-policy ...`."""

import sys

from tilde_policy.cli.app import main

sys.exit(main())
