"""The world's tasks: a shared base (base.py: Task, ObjectSpec), one package per task with its Task,
its expert's settings (with the rest pose) and its scripted expert (block_slide/, cap_twist/,
shape_insert/), and the registry of them by name (registry.py). Import a task from its package (or
from tilde_sdk.world); this face stays light, since world.py imports the base through it."""

from .base import ObjectSpec, Task

__all__ = ["ObjectSpec", "Task"]
