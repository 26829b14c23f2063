"""Behaviour cloning: an MLP on the 15-d state (BC) and a CNN on robot images (visual BC).

``BCConfig()`` is the paper's model as the authors' code built it: MLP 15 -> 128 -> 512 -> 512 -> 128 -> 12 with
BatchNorm and LeakyReLU, Adam, MSE on raw metres, no normalisation. The fixes measured in docs/learning.md are
options: ``normalize`` (standardize states and actions), ``noise_std`` (Gaussian noise on the training states, in
metres, so the policy learns to come back from states a little off the demonstrations), and ``chunk`` (predict the
next ``chunk`` actions and execute them before querying again, which damps compounding errors).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dime_cli import interrupts
from dime_cli.errors import ConfigError
from dime_cli.fields import config_options
from dime_cli.learn.dataset import Demonstrations
from dime_cli.learn.nets import (
    ConvEncoder,
    images_to_tensor,
    load_state_arrays,
    mlp,
    seed_everything,
    state_dict_arrays,
    torch,
)
from dime_cli.learn.policy import (
    ACTION_DIM,
    POLICIES,
    STATE_DIM,
    Observation,
    Policy,
    TrainedOnImages,
    read_npz,
    save_npz,
)
from dime_cli.learn.train import LEARNERS
from dime_cli.render import LEGACY_ROBOT_IMAGE_QUALITY

Progress = Callable[[int, float], None]
"""Called after each epoch with (epoch, mean training loss)."""


@dataclass
class BCConfig:
    """Model and training settings of (visual) behaviour cloning; the defaults are the paper's."""

    hidden: list[int] = field(default_factory=lambda: [128, 512, 512, 128])
    """Hidden layer widths of the MLP (visual BC: of the head after the CNN)."""
    batchnorm: bool = True
    """BatchNorm after each hidden layer (the original model has it)."""
    activation: str = "leaky_relu"
    """relu, leaky_relu or gelu."""
    normalize: bool = False
    """Standardize states and actions with the training set's statistics (the paper's model does not)."""
    noise_std: float = 0.0
    """Standard deviation of Gaussian noise added to training states (m): noise injection."""
    chunk: int = 1
    """Predict this many future actions and execute them open-loop before the next query: action chunking."""
    epochs: int = 200
    """Passes over the training set."""
    batch_size: int = 64
    """Minibatch size."""
    lr: float = 1e-3
    """Adam learning rate."""
    weight_decay: float = 0.0
    """Adam weight decay."""
    image_size: int = 64
    """Visual BC: images are resized to this square size."""
    source_image_size: int = 128
    """Visual BC: side of the recorded robot images (set from the demonstrations); evaluation renders at it."""
    source_image_quality: str = LEGACY_ROBOT_IMAGE_QUALITY
    """Visual BC: render look of the recorded robot images (set from the demonstrations; ``full`` in files from
    before the field); evaluation renders this look."""
    seed: int = 0
    """Seed of initialisation, minibatch order and noise."""

    def __post_init__(self) -> None:
        if self.chunk < 1 or self.epochs < 1 or self.batch_size < 2:
            raise ConfigError("bc: chunk and epochs must be >= 1 and batch_size >= 2")
        if self.activation not in ("relu", "leaky_relu", "gelu"):
            raise ConfigError(f"bc.activation: expected relu, leaky_relu or gelu, got '{self.activation}'")


PRESETS: dict[str, dict[str, object]] = {
    "paper": {},
    "norm": {"normalize": True},
    "norm+noise": {"normalize": True, "noise_std": 0.004},
    "norm+noise+chunk": {"normalize": True, "noise_std": 0.004, "chunk": 4},
}
"""Named BC variants measured in docs/learning.md ('paper' is the authors' model)."""


def chunk_targets(actions: np.ndarray, episode: np.ndarray, chunk: int) -> np.ndarray:
    """(N, chunk * 12): actions t .. t+chunk-1 of each transition's episode, padded with the episode's last."""
    out = np.empty((len(actions), chunk * ACTION_DIM))
    for e in np.unique(episode):
        idx = np.flatnonzero(episode == e)
        for j in range(chunk):
            out[idx, j * ACTION_DIM : (j + 1) * ACTION_DIM] = actions[
                idx[np.minimum(np.arange(len(idx)) + j, len(idx) - 1)]
            ]
    return out


class _Scaler:
    """Per-column standardization (identity when disabled)."""

    def __init__(self, mean: np.ndarray, std: np.ndarray) -> None:
        self.mean, self.std = mean.astype(np.float32), std.astype(np.float32)

    @classmethod
    def fit(cls, x: np.ndarray, enabled: bool) -> _Scaler:
        if not enabled:
            return cls(np.zeros(x.shape[1]), np.ones(x.shape[1]))
        return cls(x.mean(axis=0), np.maximum(x.std(axis=0), 1e-4))


def _train(
    net: torch.nn.Module,
    inputs: Callable[[np.ndarray], torch.Tensor],
    targets: np.ndarray,
    config: BCConfig,
    progress: Progress | None,
) -> list[float]:
    """Minibatch Adam on MSE; ``inputs(batch_indices)`` builds the network input. Returns per-epoch losses."""
    seed_everything(config.seed)
    rng = np.random.default_rng(config.seed)
    opt = torch.optim.Adam(net.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    y_all = torch.from_numpy(targets.astype(np.float32))
    n = len(targets)
    bs = min(config.batch_size, n)
    losses = []
    net.train()
    for epoch in range(config.epochs):
        order = rng.permutation(n)
        total, count = 0.0, 0
        for start in range(0, n - bs + 1, bs):  # drop the ragged last batch: BatchNorm needs > 1 sample
            idx = order[start : start + bs]
            loss = torch.nn.functional.mse_loss(net(inputs(idx)), y_all[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            total, count = total + loss.item() * len(idx), count + len(idx)
        losses.append(total / max(count, 1))
        if progress is not None:
            progress(epoch, losses[-1])
        interrupts.check()
    net.eval()
    return losses


class _ChunkedPolicy(Policy):
    """Shared act() of the BC policies: predict a chunk, execute it, predict again."""

    config: BCConfig
    a_scale: _Scaler

    def reset(self) -> None:
        """Drop the remaining actions of the current chunk."""
        self._queue: deque[np.ndarray] = deque()

    def _predict(self, observation: Observation) -> torch.Tensor:
        raise NotImplementedError

    def act(self, observation: Observation) -> np.ndarray:
        """Fingertip targets (4, 3)."""
        if not getattr(self, "_queue", None):
            with torch.no_grad():
                y = self._predict(observation).numpy()[0].astype(np.float64)
            chunk = y.reshape(self.config.chunk, ACTION_DIM) * self.a_scale.std + self.a_scale.mean
            self._queue = deque(chunk)
        return self._queue.popleft().reshape(4, 3)


@POLICIES.register("bc")
class BCPolicy(_ChunkedPolicy):
    """MLP from the 15-d state to the next fingertip targets."""

    kind = "bc"

    def __init__(self, task: str, config: BCConfig, s_scale: _Scaler, a_scale: _Scaler) -> None:
        self.task, self.config, self.s_scale, self.a_scale = task, config, s_scale, a_scale
        self.net = mlp([STATE_DIM, *config.hidden, ACTION_DIM * config.chunk], config.batchnorm, config.activation)
        self.net.eval()
        self.losses: list[float] = []
        self.reset()

    @classmethod
    def train(cls, demos: Demonstrations, config: BCConfig | None = None, progress: Progress | None = None) -> BCPolicy:
        """Fit on the demonstrations' (state, action) transitions."""
        config = config or BCConfig()
        targets = chunk_targets(demos.actions, demos.episode, config.chunk)
        seed_everything(config.seed)  # the initial weights are the seed's, whatever the process ran before
        policy = cls(
            demos.task,
            config,
            _Scaler.fit(demos.states, config.normalize),
            _Scaler.fit(demos.actions, config.normalize),
        )
        a = policy.a_scale
        y = (targets - np.tile(a.mean, config.chunk)) / np.tile(a.std, config.chunk)
        states = demos.states.astype(np.float32)
        rng = np.random.default_rng(config.seed + 1)

        def inputs(idx: np.ndarray) -> torch.Tensor:
            s = states[idx]
            if config.noise_std > 0:
                s = s + rng.normal(scale=config.noise_std, size=s.shape).astype(np.float32)
            return torch.from_numpy((s - policy.s_scale.mean) / policy.s_scale.std)

        policy.losses = _train(policy.net, inputs, y, config, progress)
        return policy

    def _predict(self, observation: Observation) -> torch.Tensor:
        s = self.check(observation).astype(np.float32)
        return self.net(torch.from_numpy(((s - self.s_scale.mean) / self.s_scale.std)[None]))

    def save(self, path: Path) -> None:
        """Weights and normalisation to one .npz."""
        arrays = {
            "s_mean": self.s_scale.mean,
            "s_std": self.s_scale.std,
            "a_mean": self.a_scale.mean,
            "a_std": self.a_scale.std,
            **state_dict_arrays(self.net, "net"),
        }
        save_npz(path, self.kind, self.task, asdict(self.config), arrays)

    @classmethod
    def load(cls, path: Path) -> BCPolicy:
        """Read a file written by :meth:`save`."""
        meta, arr = read_npz(path, cls.kind)
        policy = cls(
            meta["task"],
            BCConfig(**meta["config"]),
            _Scaler(arr["s_mean"], arr["s_std"]),
            _Scaler(arr["a_mean"], arr["a_std"]),
        )
        load_state_arrays(policy.net, arr, "net")
        policy.net.eval()
        return policy


class _VisualNet(torch.nn.Module):
    def __init__(self, config: BCConfig) -> None:
        super().__init__()
        self.encoder = ConvEncoder(out_dim=256)
        # The original visual BC: encoder -> 1024 -> 12.
        self.head = mlp([256, 1024, ACTION_DIM * config.chunk], False, config.activation)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.encoder(x))


@POLICIES.register("vbc")
class VisualBCPolicy(TrainedOnImages, _ChunkedPolicy):
    """CNN from the robot image to the next fingertip targets."""

    kind = "vbc"

    def __init__(self, task: str, config: BCConfig, a_scale: _Scaler) -> None:
        self.task, self.config, self.a_scale = task, config, a_scale
        self.net = _VisualNet(config)
        self.net.eval()
        self.losses: list[float] = []
        self.reset()

    @classmethod
    def train(
        cls, demos: Demonstrations, config: BCConfig | None = None, progress: Progress | None = None
    ) -> VisualBCPolicy:
        """Fit on the demonstrations' (image, action) transitions."""
        config = config or BCConfig(epochs=30)
        images = cls.learn_images_of(demos, config, "visual BC")
        seed_everything(config.seed)  # the initial weights are the seed's, whatever the process ran before
        policy = cls(demos.task, config, _Scaler.fit(demos.actions, config.normalize))
        a = policy.a_scale
        y = (chunk_targets(demos.actions, demos.episode, config.chunk) - np.tile(a.mean, config.chunk)) / np.tile(
            a.std, config.chunk
        )
        policy.losses = _train(
            policy.net, lambda idx: images_to_tensor(images[idx], config.image_size), y, config, progress
        )
        return policy

    def _predict(self, observation: Observation) -> torch.Tensor:
        self.check(observation, needs_image=True)
        return self.net(images_to_tensor(observation.image[None], self.config.image_size))

    def save(self, path: Path) -> None:
        """Weights and normalisation to one .npz."""
        arrays = {"a_mean": self.a_scale.mean, "a_std": self.a_scale.std, **state_dict_arrays(self.net, "net")}
        save_npz(path, self.kind, self.task, asdict(self.config), arrays)

    @classmethod
    def load(cls, path: Path) -> VisualBCPolicy:
        """Read a file written by :meth:`save`."""
        meta, arr = read_npz(path, cls.kind)
        policy = cls(meta["task"], BCConfig(**meta["config"]), _Scaler(arr["a_mean"], arr["a_std"]))
        load_state_arrays(policy.net, arr, "net")
        policy.net.eval()
        return policy


def bc_config(method: str, options: dict[str, Any]) -> BCConfig:
    """The BCConfig that ``dime train bc|vbc`` trains with: VBC's default of 30 epochs, then the ``preset``
    (default ``paper``), then the other ``options`` (BCConfig fields, checked)."""
    options = dict(options)
    preset = options.pop("preset", "paper")
    if preset not in PRESETS:
        raise ConfigError(f"bc preset: expected one of {', '.join(PRESETS)}, got '{preset}'")
    defaults = {"epochs": 30} if method == "vbc" else {}
    return BCConfig(**config_options(method, BCConfig, {**defaults, **PRESETS[preset], **options}))


@LEARNERS.register("bc")
def train_bc(demos: Demonstrations, options: dict[str, Any], progress: Progress | None = None) -> BCPolicy:
    """BC on the states (``options``: BCConfig fields and ``preset``)."""
    return BCPolicy.train(demos, bc_config("bc", options), progress)


@LEARNERS.register("vbc")
def train_vbc(demos: Demonstrations, options: dict[str, Any], progress: Progress | None = None) -> VisualBCPolicy:
    """Visual BC on the robot images (``options``: BCConfig fields and ``preset``; 30 epochs by default)."""
    return VisualBCPolicy.train(demos, bc_config("vbc", options), progress)
