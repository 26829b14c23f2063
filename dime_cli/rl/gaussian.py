"""The Gaussian MLP policy of DAPG, PPO and BCRL: a tanh MLP for the mean and a learned log standard deviation per
action dimension (state independent), as in mjrl's ``MLP`` and Stable-Baselines3's ``MlpPolicy``.

The same arrays (``w0, b0, w1, b1, ..., log_std``) drive a torch module for the gradients and a numpy forward pass
for the rollout runner (:class:`~dime_cli.rl.arrays.GaussianPolicy`, float64: its workers need no torch and give
the same actions in any process). A trained policy is
one ``.npz`` policy file of kind ``rl`` (``dime_cli.learn.policy`` format); ``dime eval`` runs it in the learners'
environment.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from dime_cli.learn.nets import torch
from dime_cli.rl.arrays import KIND, GaussianPolicy, numpy_mean  # noqa: F401  (re-exported: the numpy side)

nn = torch.nn


class GaussianMLP(nn.Module):  # type: ignore[name-defined]
    """mean = MLP_tanh(obs); action ~ N(mean, exp(log_std)^2)."""

    def __init__(
        self, obs_dim: int, act_dim: int, hidden: tuple[int, ...] = (32, 32), init_log_std: float = 0.0, seed: int = 0
    ) -> None:
        super().__init__()
        gen = torch.Generator().manual_seed(int(seed))
        sizes = [obs_dim, *hidden, act_dim]
        self.layers = nn.ModuleList(
            nn.Linear(a, b, dtype=torch.float64) for a, b in zip(sizes[:-1], sizes[1:], strict=True)
        )
        with torch.no_grad():
            for layer in self.layers:
                bound = 1.0 / math.sqrt(layer.in_features)
                layer.weight.uniform_(-bound, bound, generator=gen)
                layer.bias.zero_()
            self.layers[-1].weight.mul_(0.01)  # start near the zero action: the task posture, held
        self.log_std = nn.Parameter(torch.full((act_dim,), float(init_log_std), dtype=torch.float64))
        self.obs_dim, self.act_dim, self.hidden = obs_dim, act_dim, tuple(hidden)

    def forward(self, obs: Any) -> Any:
        """The mean action of a batch of observations."""
        x = torch.as_tensor(obs, dtype=torch.float64)
        for layer in self.layers[:-1]:
            x = torch.tanh(layer(x))
        return self.layers[-1](x)

    def log_prob(self, obs: Any, act: Any) -> Any:
        """log pi(a | s) for a batch."""
        mean = self(obs)
        a = torch.as_tensor(act, dtype=torch.float64)
        z = (a - mean) / torch.exp(self.log_std)
        return -0.5 * (z**2).sum(-1) - self.log_std.sum() - 0.5 * self.act_dim * math.log(2 * math.pi)

    def kl_from(self, obs: Any, old_mean: Any, old_log_std: Any) -> Any:
        """Mean KL(old || self) over a batch of observations (diagonal Gaussians)."""
        mean, log_std = self(obs), self.log_std
        var, old_var = torch.exp(2 * log_std), torch.exp(2 * old_log_std)
        kl = log_std - old_log_std + (old_var + (old_mean - mean) ** 2) / (2 * var) - 0.5
        return kl.sum(-1).mean()

    def flat(self) -> np.ndarray:
        """All parameters as one float64 vector."""
        return torch.cat([p.detach().reshape(-1) for p in self.parameters()]).numpy().copy()

    def set_flat(self, vector: np.ndarray) -> None:
        """Set all parameters from a vector of :meth:`flat`'s layout."""
        v = torch.as_tensor(np.asarray(vector, dtype=np.float64))
        i = 0
        with torch.no_grad():
            for p in self.parameters():
                p.copy_(v[i : i + p.numel()].reshape(p.shape))
                i += p.numel()

    def arrays(self) -> dict[str, np.ndarray]:
        """The parameters as named numpy arrays (the policy file's and the samplers' layout)."""
        out = {}
        for i, layer in enumerate(self.layers):
            out[f"w{i}"] = layer.weight.detach().numpy().copy()
            out[f"b{i}"] = layer.bias.detach().numpy().copy()
        out["log_std"] = self.log_std.detach().numpy().copy()
        return out

    def load_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        """Set the parameters from :meth:`arrays`' layout (shapes must match)."""
        with torch.no_grad():
            for i, layer in enumerate(self.layers):
                layer.weight.copy_(torch.as_tensor(arrays[f"w{i}"], dtype=torch.float64))
                layer.bias.copy_(torch.as_tensor(arrays[f"b{i}"], dtype=torch.float64))
            self.log_std.copy_(torch.as_tensor(arrays["log_std"], dtype=torch.float64))


def save_policy(path: Path, arrays: dict[str, np.ndarray], env_config: dict[str, Any], method: str) -> None:
    """Write an RL policy file (kind ``rl``): its arrays and the environment it acts in."""
    GaussianPolicy(str(env_config["task"]), arrays, {"method": method, "env": env_config}).save(path)


def load_policy_arrays(path: Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """(config, arrays) of an RL policy file; any other file is a one-line error."""
    policy = GaussianPolicy.load(path)
    return policy.config, policy.arrays
