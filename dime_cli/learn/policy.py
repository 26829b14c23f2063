"""The policy interface every learner implements, its observation, and the one policy file format.

A policy file is an ``.npz`` archive (no pickle): a ``meta`` entry holding JSON (the policy kind, the task it was
trained for, its config) and named numpy arrays (training data, or a torch ``state_dict`` converted to numpy).
:func:`load_policy` reads the kind and hands the file to that learner's class, so ``dime eval`` takes any policy.
"""

from __future__ import annotations

import json
import zipfile
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from dime_cli.errors import ConfigError, DimeError
from dime_cli.outputs import output_folder
from dime_cli.registry import Registry
from dime_cli.render import ROBOT_IMAGE_QUALITY

if TYPE_CHECKING:
    from dime_cli.learn.dataset import Demonstrations

STATE_DIM = 15
"""The paper's state: 4 fingertips (index, middle, ring, thumb; x, y, z) then the object position, wrist frame (m)."""
ACTION_DIM = 12
"""The paper's action: 4 fingertip targets (index, middle, ring, thumb; x, y, z), wrist frame (m)."""
FORMAT_VERSION = 1


@dataclass(frozen=True)
class Observation:
    """What a policy sees at one step."""

    state: np.ndarray
    """(15,) float: the 4 measured fingertip positions then the object position, wrist frame, metres."""
    task: str
    """Name of the task being run (``rotate``, ``flip``, ``spin``); a policy refuses another task's observations."""
    image: np.ndarray | None = None
    """(H, W, 3) uint8 RGB robot image, for the visual learners; None when not rendered."""
    joints: np.ndarray | None = None
    """(16,) measured joint angles (rad, command order), which a real hand's encoders report (the RL policies
    observe them); None where the source has none (recorded demonstrations)."""
    object_quaternion: np.ndarray | None = None
    """(4,) the object's orientation (w, x, y, z, world frame, exact: the RL policies' privileged input); None
    where the source has none."""
    goal: np.ndarray | None = None
    """(16,) the joint goal the hand's controller holds (rad, command order), which the RL policies that change
    their goal observe; None where the source has none."""

    @property
    def fingertips(self) -> np.ndarray:
        """The 4 fingertip positions as (4, 3)."""
        return np.asarray(self.state[:12]).reshape(4, 3)

    @property
    def object_position(self) -> np.ndarray:
        """The object position (3,)."""
        return np.asarray(self.state[12:15])


class Policy(ABC):
    """Maps observations to actions, trained for one task: fingertip targets (the imitation learners), or the
    16 normalized joint targets of the RL policies (the rollout job's action space says which)."""

    kind: ClassVar[str]
    task: str

    @property
    def image_size(self) -> int:
        """Side of the square robot image the policy observes (pixels); 0: it observes the state only."""
        return 0

    @property
    def image_quality(self) -> str:
        """Render look of the robot image the policy observes (:data:`~dime_cli.render.RENDER_QUALITIES`): an
        image policy's is the look of the images it was trained on."""
        return ROBOT_IMAGE_QUALITY

    @abstractmethod
    def reset(self) -> None:
        """Forget per-episode memory (action chunks, last action); called at every episode start."""

    @abstractmethod
    def act(self, observation: Observation) -> np.ndarray:
        """The action: 4 fingertip targets (4, 3), wrist frame, metres (an RL policy: its (16,) joint targets)."""

    @abstractmethod
    def save(self, path: Path) -> None:
        """Write the policy to one ``.npz`` file."""

    @classmethod
    @abstractmethod
    def load(cls, path: Path) -> Policy:
        """Read a policy written by :meth:`save`."""

    def check(self, observation: Observation, *, needs_image: bool = False) -> np.ndarray:
        """Validate an observation against this policy (task, shape, finite values); returns the state."""
        if observation.task != self.task:
            raise DimeError(
                f"this {self.kind} policy was trained for task '{self.task}' and refuses observations of "
                f"task '{observation.task}'"
            )
        state = np.asarray(observation.state, dtype=np.float64)
        if state.shape != (STATE_DIM,) or not np.all(np.isfinite(state)):
            raise DimeError(f"observation.state: expected {STATE_DIM} finite numbers, got shape {state.shape}")
        if needs_image and observation.image is None:
            raise DimeError(f"this {self.kind} policy needs observation.image (a robot image); none was given")
        return state


class TrainedOnImages:
    """The image policies' part (VINN, visual BC; listed before :class:`Policy` in their bases): the size and look
    of the robot images a policy learned from, kept in its config's ``source_image_size`` and
    ``source_image_quality``, are the size and look evaluation renders for it."""

    config: Any

    @property
    def image_size(self) -> int:
        """The side of the images it was trained on."""
        return int(self.config.source_image_size)

    @property
    def image_quality(self) -> str:
        """The look of the images it was trained on."""
        return str(self.config.source_image_quality)

    @staticmethod
    def learn_images_of(demos: Demonstrations, config: Any, learner: str) -> np.ndarray:
        """``demos``' robot images, their size and look written into ``config``; a ConfigError naming
        ``learner`` when the demonstrations have none."""
        if demos.images is None:
            raise ConfigError(f"{learner} needs robot images; the '{demos.task}' demonstrations have none")
        config.source_image_size = int(demos.images.shape[1])
        config.source_image_quality = demos.image_quality
        return demos.images


class StochasticPolicy(Policy):
    """A policy that can also draw its action from a distribution (RL sampling): the rollout runner seeds the
    generator per job, so a draw depends on the job alone; :meth:`Policy.act` stays the deterministic action."""

    @abstractmethod
    def sample(self, observation: Observation, rng: np.random.Generator) -> tuple[np.ndarray, float]:
        """(an action drawn with ``rng``, its log-probability log pi(a | s))."""


POLICIES: Registry[type[Policy]] = Registry(
    "policy kind",
    plugins=(
        "dime_cli.learn.inn",
        "dime_cli.learn.vinn",
        "dime_cli.learn.bc",
        "dime_cli.learn.scripted",
        "dime_cli.learn.baselines",
    ),
)
"""Policy classes by kind; each learner module registers its own (imported when a file of an unknown kind loads)."""


def save_npz(path: Path, kind: str, task: str, config: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    """Write a policy file: JSON metadata plus named arrays, atomically (a crash never leaves half a file)."""
    path = Path(path)
    output_folder(path.parent)
    meta = {"format": FORMAT_VERSION, "kind": kind, "task": task, "config": config}
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        payload: dict[str, Any] = {"meta": np.array(json.dumps(meta)), **arrays}
        np.savez_compressed(fh, **payload)
    tmp.replace(path)


def read_npz(path: Path, kind: str | None = None) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Read a policy file's metadata and arrays; a missing, foreign or wrong-kind file is a one-line error."""
    path = Path(path)
    if not path.is_file():
        raise DimeError(f"{path}: no such policy file")
    try:
        with np.load(path, allow_pickle=False) as npz:
            meta = json.loads(str(npz["meta"]))
            arrays = {k: npz[k] for k in npz.files if k != "meta"}
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, json.JSONDecodeError):
        raise ConfigError(f"{path}: not a dime policy file (expected an .npz written by 'dime train')") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT_VERSION or "kind" not in meta:
        found = meta.get("format") if isinstance(meta, dict) else "?"
        raise ConfigError(f"{path}: unsupported policy file format {found} (this dime reads {FORMAT_VERSION})")
    if kind is not None and meta["kind"] != kind:
        raise ConfigError(f"{path}: is a '{meta['kind']}' policy, expected '{kind}'")
    return meta, arrays


def load_policy(path: Path) -> Policy:
    """Load any policy file written by ``dime train`` (the kind is read from the file)."""
    meta, _ = read_npz(path)
    try:
        cls = POLICIES.get(meta["kind"])
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    return cls.load(Path(path))
