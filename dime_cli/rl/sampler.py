"""RL sampling on the rollout runner: episodes of a Gaussian policy in the learners' environment, as the
algorithms read them.

The episodes run on :mod:`dime_cli.learn.runner`, the one rollout runner of ``dime eval`` and ``dime benchmark``
(in this process, in worker processes, or on a Ray cluster with ``--ray-address``). An episode is the job of its
reset seed and its noise seed (:meth:`~dime_cli.rl.env.RLEnvConfig.job`: joint-target actions, a fixed horizon,
the Gaussian policy's draws from a generator seeded by the job), so every runner gives the same batch for the same
jobs, in job order. The policy travels as its numpy arrays (:class:`~dime_cli.rl.arrays.GaussianPolicy`: no torch
in the workers). What is RL's own here is only the shape of the result: the dicts that DAPG's update reads.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from dime_cli.learn.runner import RolloutJob, RolloutResult, Runner
from dime_cli.rl.arrays import GaussianPolicy
from dime_cli.rl.env import RLEnvConfig, observation_vector

Episode = dict[str, Any]
"""obs (T, the environment's obs_dim; the turn from its first row; the goal held before each action), actions (T, 16)
(as sampled, before the env clips them), log_probs (T,) (sampled episodes) or None, rewards (T,), success (bool: at
any control period), dropped (bool: it ended dropped, never having succeeded), terms (per-term sums, ``total`` among
them), seed (int)."""


def episode(result: RolloutResult, env: RLEnvConfig) -> Episode:
    """The algorithms' view of one runner result (a job of ``env.job``)."""
    t = result.trajectory
    assert t is not None, "RL jobs ask for trajectories"
    return {
        "obs": observation_vector(
            t.states, t.joints, t.quaternions, None, env.turn, t.goals if env.observes_goal else None
        ).astype(np.float64),
        "actions": t.actions,
        "log_probs": t.log_probs,
        "rewards": t.rewards,
        "success": result.trial.outcome == "success",
        "dropped": result.trial.outcome == "dropped",
        "terms": {name: float(v.sum()) for name, v in t.terms.items()},
        "seed": result.trial.seed,
    }


def sample(
    runner: Runner, env: RLEnvConfig, arrays: dict[str, np.ndarray], jobs: Sequence[RolloutJob]
) -> list[Episode]:
    """The episodes of ``jobs`` of the Gaussian policy ``arrays`` in ``env``, in job order."""
    return [episode(r, env) for r in runner.run(GaussianPolicy.in_env(env, arrays), jobs)]


def evaluation_jobs(env: RLEnvConfig, n: int, seed: int = 0) -> list[RolloutJob]:
    """Mean-action episodes on the reset seeds ``seed`` .. ``seed + n - 1`` (held out: below 10**6)."""
    return [env.job(seed + i) for i in range(n)]
