"""VINN: nearest neighbours on BYOL embeddings of the robot image, distance-weighted as in the VINN paper.

The k nearest training images (Euclidean distance between embeddings) vote with weights softmax(-d / T): closer
neighbours count exponentially more (Pari et al., 2021). The original DIME code averaged the k actions uniformly;
``weighting='uniform'`` reproduces that. T is ``temperature`` times the training set's median nearest-neighbour
distance, so the setting does not depend on the embedding's arbitrary scale.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dime_cli.errors import ConfigError
from dime_cli.fields import config_options
from dime_cli.learn.byol import BYOLConfig, embed, train_byol
from dime_cli.learn.dataset import Demonstrations
from dime_cli.learn.knn_index import BruteForceIndex
from dime_cli.learn.nets import ConvEncoder, load_state_arrays, state_dict_arrays
from dime_cli.learn.policy import POLICIES, Observation, Policy, TrainedOnImages, read_npz, save_npz
from dime_cli.learn.train import LEARNERS, Progress
from dime_cli.render import LEGACY_ROBOT_IMAGE_QUALITY


@dataclass
class VINNConfig:
    """Neighbour search over embeddings, and the BYOL encoder's training."""

    k: int = 5
    """Number of neighbours."""
    weighting: str = "softmax"
    """``softmax`` (the VINN paper: exp(-d / T)) or ``uniform`` (the original DIME code)."""
    temperature: float = 1.0
    """T in units of the training set's median nearest-neighbour distance."""
    byol: BYOLConfig = field(default_factory=BYOLConfig)
    """The encoder and its self-supervised training."""
    source_image_size: int = 128
    """Side of the recorded robot images (set from the demonstrations); evaluation renders at this size."""
    source_image_quality: str = LEGACY_ROBOT_IMAGE_QUALITY
    """Render look of the recorded robot images (set from the demonstrations; ``full`` in files from before the
    field); evaluation renders this look."""

    def __post_init__(self) -> None:
        if isinstance(self.byol, dict):
            self.byol = BYOLConfig(**self.byol)
        if self.k < 1 or self.temperature <= 0:
            raise ConfigError("vinn: k must be >= 1 and temperature > 0")
        if self.weighting not in ("softmax", "uniform"):
            raise ConfigError(f"vinn.weighting: expected softmax or uniform, got '{self.weighting}'")


def softmax_average(actions: np.ndarray, dist: np.ndarray, temperature: float) -> np.ndarray:
    """Average of actions weighted by softmax(-dist / temperature)."""
    logits = -(dist - dist.min()) / temperature
    w = np.exp(logits)
    return (w[:, None] * actions).sum(axis=0) / w.sum()


@POLICIES.register("vinn")
class VINNPolicy(TrainedOnImages, Policy):
    """k-NN on image embeddings."""

    kind = "vinn"

    def __init__(
        self,
        task: str,
        encoder: ConvEncoder,
        embeddings: np.ndarray,
        actions: np.ndarray,
        config: VINNConfig,
        scale: float,
    ) -> None:
        self.task, self.encoder, self.config, self.scale = task, encoder, config, scale
        self.embeddings, self.actions = embeddings, actions
        self.index = BruteForceIndex(embeddings)  # embeddings are 256-d: trees do not prune there
        self.losses: list[float] = []

    @classmethod
    def train(
        cls,
        demos: Demonstrations,
        config: VINNConfig | None = None,
        progress: Callable[[int, float], None] | None = None,
    ) -> VINNPolicy:
        """BYOL on the demonstrations' images, then index their embeddings."""
        config = config or VINNConfig()
        images = cls.learn_images_of(demos, config, "VINN")
        encoder, losses = train_byol(images, config.byol, progress)
        emb = embed(encoder, images, config.byol.image_size)
        policy = cls(demos.task, encoder, emb, demos.actions.copy(), config, _nn_scale(emb))
        policy.losses = losses
        return policy

    def reset(self) -> None:
        """VINN keeps no per-episode memory."""

    def act(self, observation: Observation) -> np.ndarray:
        """Fingertip targets (4, 3) from the observation's robot image."""
        self.check(observation, needs_image=True)
        q = embed(self.encoder, observation.image[None], self.config.byol.image_size)[0]
        idx, dist = self.index.query(q, self.config.k)
        if self.config.weighting == "uniform":
            return self.actions[idx].mean(axis=0).reshape(4, 3)
        return softmax_average(self.actions[idx], dist, self.config.temperature * self.scale).reshape(4, 3)

    def save(self, path: Path) -> None:
        """Encoder weights, embeddings and actions to one .npz."""
        arrays = {
            "embeddings": self.embeddings,
            "actions": self.actions,
            "scale": np.array(self.scale),
            **state_dict_arrays(self.encoder, "encoder"),
        }
        save_npz(path, self.kind, self.task, asdict(self.config), arrays)

    @classmethod
    def load(cls, path: Path) -> VINNPolicy:
        """Read a file written by :meth:`save`."""
        meta, arr = read_npz(path, cls.kind)
        config = VINNConfig(**meta["config"])
        encoder = ConvEncoder(config.byol.width, config.byol.embed_dim)
        load_state_arrays(encoder, arr, "encoder")
        encoder.eval()
        return cls(meta["task"], encoder, arr["embeddings"], arr["actions"], config, float(arr["scale"]))


def _nn_scale(emb: np.ndarray) -> float:
    """Median distance from each embedding to its nearest other embedding (on at most 2000 of them)."""
    sample = emb[:: max(1, len(emb) // 2000)]
    if len(sample) < 2:
        return 1.0
    d = np.sqrt(np.maximum(((sample[:, None] - sample[None]) ** 2).sum(-1), 0))
    np.fill_diagonal(d, np.inf)
    return float(max(np.median(d.min(axis=1)), 1e-9))


@LEARNERS.register("vinn")
def train_vinn(demos: Demonstrations, options: dict[str, Any], progress: Progress | None = None) -> VINNPolicy:
    """BYOL on the images, then the embedding index (``options``: VINNConfig fields, BYOL's as ``byol_KEY``)."""
    return VINNPolicy.train(demos, vinn_config(options), progress)


def vinn_config(options: dict[str, Any]) -> VINNConfig:
    """The VINNConfig that ``dime train vinn`` trains with: VINNConfig fields, BYOL's as ``byol_KEY`` (checked)."""
    own = {k: v for k, v in options.items() if not k.startswith("byol_")}
    byol = {k[5:]: v for k, v in options.items() if k.startswith("byol_")}
    config = VINNConfig(**config_options("vinn", VINNConfig, own))
    config.byol = BYOLConfig(**config_options("vinn", BYOLConfig, byol, prefix="byol_"))
    return config
