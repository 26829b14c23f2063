"""INN: nearest-neighbour imitation on the paper's 15-d state (numpy only).

Distances are Euclidean on **standardized** states (per-component mean and standard deviation of the training set,
the standard deviation floored at ``min_std`` metres so a component that never moves is not amplified into noise),
each component then **multiplied** by its weight. A weight of 2 on the thumb makes a thumb difference count twice as
much as the same standardized difference elsewhere. (The original code added a constant to the thumb's distance,
which shifts every candidate equally and never changes a ranking.)

Two estimators over the k neighbours: ``knn`` (a weighted average, uniform or inverse-distance; an exact match
returns its own action) and ``lwr`` (locally weighted linear regression with a Gaussian kernel, ridge-regularised).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dime_cli.errors import ConfigError, DimeError
from dime_cli.fields import config_options
from dime_cli.learn.dataset import Demonstrations
from dime_cli.learn.knn_index import AUTO_THRESHOLD, NeighbourIndex, build_index
from dime_cli.learn.policy import ACTION_DIM, POLICIES, STATE_DIM, Observation, Policy, read_npz, save_npz
from dime_cli.learn.train import LEARNERS, Progress

GROUPS = ("index", "middle", "ring", "thumb", "object")
"""The state's five 3-d groups, in order."""


@dataclass
class INNConfig:
    """How the INN policy matches states and combines neighbours."""

    k: int = 1
    """Number of neighbours (1 follows one demonstration exactly; more average across demonstrations)."""
    estimator: str = "knn"
    """``knn`` (weighted average of the neighbours' actions) or ``lwr`` (locally weighted linear regression)."""
    weighting: str = "inverse"
    """For ``knn``: ``uniform`` or ``inverse`` (1/distance; an exact match returns its own action)."""
    weights: list[float] = field(default_factory=lambda: [1.0, 1.0, 1.0, 2.0, 1.0])
    """Multipliers of the standardized components: 5 values (index, middle, ring, thumb, object) or 15. The thumb
    counts twice by default: the paper gives the thumb priority in INN's distance (the thumb opposes the other
    fingers in every task, so a neighbour with the thumb elsewhere acts on the object differently)."""
    min_std: float = 1e-3
    """Floor of the per-component standard deviation (m), so near-constant components are not amplified."""
    ridge: float = 1e-3
    """For ``lwr``: ridge penalty on the local slopes."""
    index: str = "auto"
    """``auto`` (exact brute force for small sets, the exact KD-tree beyond ``index_threshold``), ``brute`` or
    ``kdtree``."""
    index_threshold: int = AUTO_THRESHOLD
    """Training-set size above which ``auto`` builds the tree."""

    def __post_init__(self) -> None:
        if self.k < 1:
            raise ConfigError(f"inn.k: expected a positive integer, got {self.k}")
        if self.estimator not in ("knn", "lwr"):
            raise ConfigError(f"inn.estimator: expected knn or lwr, got '{self.estimator}'")
        if self.weighting not in ("uniform", "inverse"):
            raise ConfigError(f"inn.weighting: expected uniform or inverse, got '{self.weighting}'")
        if len(self.weights) not in (len(GROUPS), STATE_DIM) or min(self.weights) < 0:
            raise ConfigError(f"inn.weights: expected 5 or 15 non-negative numbers, got {list(self.weights)}")
        if self.index not in ("auto", "brute", "kdtree"):
            raise ConfigError(f"inn.index: expected auto, brute or kdtree, got '{self.index}'")

    def component_weights(self) -> np.ndarray:
        """The 15 per-component multipliers."""
        w = np.asarray(self.weights, dtype=np.float64)
        return np.repeat(w, 3) if len(w) == len(GROUPS) else w


class Standardizer:
    """z = (x - mean) / max(std, min_std) * weight, per component."""

    def __init__(self, mean: np.ndarray, std: np.ndarray, weight: np.ndarray) -> None:
        self.mean, self.std, self.weight = mean, std, weight

    @classmethod
    def fit(cls, states: np.ndarray, weight: np.ndarray, min_std: float) -> Standardizer:
        """Statistics of a training set."""
        return cls(states.mean(axis=0), np.maximum(states.std(axis=0), min_std), weight)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return (x - self.mean) / self.std * self.weight


def nearest_average(actions: np.ndarray, dist: np.ndarray, weighting: str) -> np.ndarray:
    """Average of neighbour actions, uniform or by inverse distance (an exact match wins outright)."""
    if weighting == "uniform":
        return actions.mean(axis=0)
    if dist[0] == 0.0:
        return actions[dist == 0.0].mean(axis=0)
    w = 1.0 / dist
    return (w[:, None] * actions).sum(axis=0) / w.sum()


def local_linear(z: np.ndarray, actions: np.ndarray, dist: np.ndarray, q: np.ndarray, ridge: float) -> np.ndarray:
    """Locally weighted linear regression at ``q`` from neighbours ``z`` (Gaussian kernel, bandwidth: k-th distance)."""
    h = max(float(dist[-1]), 1e-9)
    w = np.exp(-((dist / h) ** 2))
    a = np.hstack([np.ones((len(z), 1)), z - q])
    aw = a * w[:, None]
    reg = np.full(a.shape[1], ridge * w.sum())
    reg[0] = 1e-12  # the intercept is the prediction: not penalised
    beta = np.linalg.solve(aw.T @ a + np.diag(reg), aw.T @ actions)
    return beta[0]


@POLICIES.register("inn")
class INNPolicy(Policy):
    """Nearest-neighbour imitation on the 15-d state."""

    kind = "inn"

    def __init__(self, task: str, states: np.ndarray, actions: np.ndarray, config: INNConfig | None = None) -> None:
        states = np.asarray(states, dtype=np.float64)
        actions = np.asarray(actions, dtype=np.float64)
        if states.ndim != 2 or states.shape[1] != STATE_DIM or len(states) == 0:
            raise DimeError(f"inn: states must be (N, {STATE_DIM}) with N > 0, got {states.shape}")
        if actions.shape != (len(states), ACTION_DIM):
            raise DimeError(f"inn: actions must be ({len(states)}, {ACTION_DIM}), got {actions.shape}")
        self.task = task
        self.config = config or INNConfig()
        self.states, self.actions = states, actions
        self.scaler = Standardizer.fit(states, self.config.component_weights(), self.config.min_std)
        self.z = self.scaler(states)
        self.index: NeighbourIndex = build_index(self.z, self.config.index, self.config.index_threshold)

    def neighbours(self, state: np.ndarray, k: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Indices and weighted standardized distances of the k nearest training states."""
        return self.index.query(self.scaler(np.asarray(state, dtype=np.float64)), k or self.config.k)

    def predict(self, state: np.ndarray) -> np.ndarray:
        """The 12-d action for one 15-d state."""
        q = self.scaler(np.asarray(state, dtype=np.float64))
        idx, dist = self.index.query(q, self.config.k)
        if self.config.estimator == "lwr" and len(idx) > 1:
            return local_linear(self.z[idx], self.actions[idx], dist, q, self.config.ridge)
        return nearest_average(self.actions[idx], dist, self.config.weighting)

    def reset(self) -> None:
        """INN keeps no per-episode memory."""

    def act(self, observation: Observation) -> np.ndarray:
        """Fingertip targets (4, 3) for the observation."""
        return self.predict(self.check(observation)).reshape(4, 3)

    def save(self, path: Path) -> None:
        """Write the training set and config to one .npz."""
        save_npz(path, self.kind, self.task, asdict(self.config), {"states": self.states, "actions": self.actions})

    @classmethod
    def load(cls, path: Path) -> INNPolicy:
        """Read a file written by :meth:`save`."""
        meta, arrays = read_npz(path, cls.kind)
        return cls(meta["task"], arrays["states"], arrays["actions"], INNConfig(**meta["config"]))


@LEARNERS.register("inn")
def train_inn(demos: Demonstrations, options: dict[str, Any], progress: Progress | None = None) -> INNPolicy:
    """INN needs no training: it indexes the demonstrations' states (``options``: INNConfig fields)."""
    return INNPolicy(demos.task, demos.states, demos.actions, INNConfig(**config_options("inn", INNConfig, options)))
