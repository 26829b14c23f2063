"""Learning from recorded episodes: INN, VINN (BYOL), BC, a scripted operator, Gymnasium envs, evaluation.

Everything that needs torch, gymnasium or matplotlib imports them lazily through :func:`require`, so the core
tool (and ``import dime_cli.learn``) works without the ``learn`` extra.
"""

from __future__ import annotations

from dime_cli.learn.extra import require
from dime_cli.learn.policy import Observation, Policy, load_policy

__all__ = ["Observation", "Policy", "load_policy", "require"]
