"""Train any learner by name on demonstrations: the one entry point behind ``dime train`` and ``dime benchmark``."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from dime_cli.learn.dataset import Demonstrations
from dime_cli.learn.policy import Policy
from dime_cli.registry import Registry

Progress = Callable[[int, float], None]
"""Called by a learner with (epoch, loss)."""
Learner = Callable[[Demonstrations, dict[str, Any], Progress | None], Policy]
"""Fits a policy on demonstrations; the options are fields of that learner's config."""
LEARNERS: Registry[Learner] = Registry(
    "method", plugins=("dime_cli.learn.inn", "dime_cli.learn.vinn", "dime_cli.learn.bc")
)
"""The learners ``dime train`` knows, by method name; each registers beside its policy class."""
ACTION_SHIFT = 1
"""Default pairing: each state with the next transition's fingertip targets."""


def train_policy(
    method: str,
    demos: Demonstrations,
    options: dict[str, Any] | None = None,
    progress: Callable[[int, float], None] | None = None,
) -> Policy:
    """Fit ``method`` on ``demos``; ``options`` are fields of that learner's config (BC also takes ``preset``).

    ``action_shift`` (default 1) pairs each state with the next transition's action (see
    :meth:`Demonstrations.shifted`); 0 trains on the pairs exactly as recorded.
    """
    options = dict(options or {})
    demos = demos.shifted(int(options.pop("action_shift", ACTION_SHIFT)))
    return LEARNERS.get(method)(demos, options, progress)


def planned_epochs(method: str, options: dict[str, Any]) -> int:
    """How many epochs ``train_policy(method, ..., options)`` runs, read from the config the learner itself builds
    (BC and VBC: ``epochs``; VINN: BYOL's; 1 for INN, which only indexes): the total of a progress bar. A bad
    option is the learner's own one-line error, before any training."""
    if method in ("bc", "vbc"):
        from dime_cli.learn.bc import bc_config

        return bc_config(method, options).epochs
    if method == "vinn":
        from dime_cli.learn.vinn import vinn_config

        return vinn_config(options).byol.epochs
    return 1
