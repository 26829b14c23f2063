"""The three in-hand tasks of the paper (flip, spin, rotate) as MuJoCo scenes with seeded resets and rewards.

``make_task("rotate", target_angle_deg=180)`` builds a task from its registered name and config options;
``task.build(desc)`` compiles its scene for a hand.
"""

from __future__ import annotations

from typing import Any

from dime_cli.errors import ConfigError
from dime_cli.fields import config_options
from dime_cli.tasknames import VARIANTS
from dime_cli.tasks.base import TASKS, ObjectState, Task, TaskConfig, TaskStatus

# The import order is the registration order: flip, spin, rotate (the paper's).
# isort: off
from dime_cli.tasks.flip import FlipConfig, FlipTask
from dime_cli.tasks.spin import SpinConfig, SpinTask
from dime_cli.tasks.rotate import RotateConfig, RotateTask

# isort: on


def task_names() -> list[str]:
    """Every name a ``--task`` accepts: the registered tasks, then their variants (``dime_cli.tasknames``)."""
    return [*TASKS.names(), *VARIANTS]


def resolve_task(name: str) -> tuple[str, dict[str, Any]]:
    """A task or variant name -> (registered task, the variant's options); unknown names are a ConfigError."""
    if name in VARIANTS:
        base, options = VARIANTS[name]
        return base, dict(options)
    if name in TASKS:
        return name, {}
    raise ConfigError(f"unknown task '{name}' (tasks: {', '.join(task_names())})")


def make_task(name: str, **options: Any) -> Task:
    """A task by registered name or variant, its config built from ``options`` (config field names, over the
    variant's); bad input is a ConfigError."""
    name, variant = resolve_task(name)
    options = variant | options
    cls = TASKS.get(name)
    return cls(cls.config_type(**config_options(f"task '{name}'", cls.config_type, options)))


__all__ = [
    "TASKS",
    "FlipConfig",
    "FlipTask",
    "ObjectState",
    "RotateConfig",
    "RotateTask",
    "SpinConfig",
    "SpinTask",
    "Task",
    "TaskConfig",
    "TaskStatus",
    "make_task",
    "task_names",
]
