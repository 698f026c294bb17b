"""Applications built on the SDK, each a library the `tilde` CLI renders: the fuzz suite, flashing,
the monitor, replay, plots and the SDK's demo job. May import every layer but cli."""
