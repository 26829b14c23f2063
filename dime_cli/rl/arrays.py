"""The Gaussian MLP policy in numpy, from its arrays: what the rollout runner's workers run (no torch there).

:class:`GaussianPolicy` is a :class:`~dime_cli.learn.policy.StochasticPolicy` over the learners' observation
(``RLEnvConfig.obs_dim``) and 16 joint targets: :meth:`GaussianPolicy.act` is the mean action (evaluation),
:meth:`GaussianPolicy.sample` a draw from N(mean, exp(log_std)^2) with the job's generator and its log-probability (RL
sampling).
"""

from __future__ import annotations

import math
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from dime_cli.errors import ConfigError
from dime_cli.learn.policy import Observation, StochasticPolicy, read_npz, save_npz
from dime_cli.rl import KIND
from dime_cli.rl.env import RLEnvConfig, observed, stored_env


def numpy_mean(arrays: dict[str, np.ndarray], obs: np.ndarray) -> np.ndarray:
    """The mean action of :class:`GaussianMLP` from its arrays, in numpy (float64)."""
    n = sum(1 for k in arrays if k.startswith("w"))
    x = np.asarray(obs, dtype=np.float64)
    for i in range(n):
        x = x @ arrays[f"w{i}"].T + arrays[f"b{i}"]
        if i < n - 1:
            x = np.tanh(x)
    return x


class GaussianPolicy(StochasticPolicy):
    """mean = MLP_tanh(obs) from ``w0, b0, w1, b1, ...``; action ~ N(mean, exp(log_std)^2) (see the module)."""

    kind = KIND

    def __init__(self, task: str, arrays: dict[str, np.ndarray], config: dict[str, Any] | None = None) -> None:
        self.task = task
        self.arrays = {k: np.asarray(v, dtype=np.float64) for k, v in arrays.items()}
        self.config = dict(config or {})
        """The policy file's config: ``method`` and the ``env`` (RLEnvConfig fields) it acts in."""
        self._std = np.exp(self.arrays["log_std"])
        self.env = RLEnvConfig(**stored_env({"task": task, **self.config.get("env", {})}))
        """The environment the policy acts in (what it observes: the turn, the goal)."""
        width, expected = self.arrays["w0"].shape[1], self.env.obs_dim
        if width != expected:
            turn = "with" if self.env.turn else "without"
            goal = "with" if self.env.observes_goal else "without"
            raise ConfigError(
                f"an RL policy for a {width}-d observation; its environment ({turn} the object's turn, {goal} the "
                f"joint goal) observes {expected}"
            )
        self._start: np.ndarray | None = None

    @classmethod
    def in_env(cls, env: RLEnvConfig, arrays: dict[str, np.ndarray]) -> GaussianPolicy:
        """The policy of ``arrays`` acting in ``env`` (its observation, with or without the turn)."""
        return cls(env.task, arrays, {"env": asdict(env)})

    def reset(self) -> None:
        """Forget the episode's start (the next observation is the first of an episode)."""
        self._start = None

    def act(self, observation: Observation) -> np.ndarray:
        """The mean action (16,) of an observation (the first since :meth:`reset` starts the object's turn)."""
        self.check(observation)
        if self._start is None and observation.object_quaternion is not None:
            self._start = np.asarray(observation.object_quaternion, dtype=np.float64)
        return numpy_mean(self.arrays, observed(observation, self._start, self.env))

    def sample(self, observation: Observation, rng: np.random.Generator) -> tuple[np.ndarray, float]:
        """A draw mean + std * z (z from ``rng``) and its log-probability."""
        mean = self.act(observation)
        z = rng.standard_normal(mean.shape)
        log_std = self.arrays["log_std"]
        log_prob = -0.5 * float(z @ z) - float(log_std.sum()) - 0.5 * len(z) * math.log(2 * math.pi)
        return mean + self._std * z, log_prob

    def save(self, path: Path) -> None:
        """Write the policy file (kind ``rl``): the arrays and the environment it acts in."""
        save_npz(path, KIND, self.task, self.config, self.arrays)

    @classmethod
    def load(cls, path: Path) -> GaussianPolicy:
        """Read an RL policy file; any other file is a one-line error."""
        meta, arrays = read_npz(path, KIND)
        config = meta.get("config", {})
        if "env" not in config or "log_std" not in arrays or "w0" not in arrays:
            raise ConfigError(f"{path}: an 'rl' policy file without its environment, w0 or log_std")
        return cls(str(meta["task"]), arrays, config)
