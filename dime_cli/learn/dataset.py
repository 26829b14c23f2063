"""Demonstrations as arrays for the learners: the filtered (state, action) transitions of a set of episodes.

Read from a folder of MCAP episodes (through ``dime_cli.episodes``) or from an ``.npz`` export. States are the
paper's 15-d vector, actions the 12-d fingertip targets, both in the wrist frame (m); images are the robot images
recorded with each transition, when the episodes have them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dime_cli.errors import DimeError
from dime_cli.learn.policy import ACTION_DIM, STATE_DIM
from dime_cli.render import LEGACY_ROBOT_IMAGE_QUALITY, check_quality


@dataclass
class Demonstrations:
    """Transitions of several episodes, concatenated in episode order."""

    task: str
    """The task every episode was recorded for."""
    states: np.ndarray
    """(N, 15) fingertips then object position (m)."""
    actions: np.ndarray
    """(N, 12) fingertip targets (m)."""
    episode: np.ndarray
    """(N,) int: which episode (0-based, in file order) each transition belongs to."""
    images: np.ndarray | None = None
    """(N, H, W, 3) uint8 RGB robot images, or None."""
    image_quality: str = LEGACY_ROBOT_IMAGE_QUALITY
    """Render look of the images (the episodes' ``robot_image_quality``; ``full`` for sets from before it)."""

    def __post_init__(self) -> None:
        n = len(self.states)
        if self.states.shape != (n, STATE_DIM) or self.actions.shape != (n, ACTION_DIM) or self.episode.shape != (n,):
            raise DimeError(
                f"demonstrations of '{self.task}': expected states (N, 15), actions (N, 12), episode (N,); got "
                f"{self.states.shape}, {self.actions.shape}, {self.episode.shape}"
            )
        if self.images is not None and len(self.images) != n:
            raise DimeError(f"demonstrations of '{self.task}': {len(self.images)} images for {n} transitions")
        check_quality(self.image_quality, f"demonstrations of '{self.task}': image_quality")

    @property
    def n_episodes(self) -> int:
        """Number of episodes."""
        return int(self.episode.max()) + 1 if len(self.episode) else 0

    def first(self, n_episodes: int) -> Demonstrations:
        """The first ``n_episodes`` episodes (for learning curves over the number of demonstrations)."""
        if n_episodes > self.n_episodes:
            raise DimeError(f"asked for {n_episodes} demonstrations of '{self.task}', only {self.n_episodes} exist")
        keep = self.episode < n_episodes
        images = None if self.images is None else self.images[keep]
        return Demonstrations(
            self.task, self.states[keep], self.actions[keep], self.episode[keep], images, self.image_quality
        )

    def shifted(self, steps: int) -> Demonstrations:
        """Each state paired with the action recorded ``steps`` transitions later (the episode's last one at its end).

        The recorded action is the target being tracked *at* the sample time; at 5 Hz the next sample's target is
        where the controller should head during the coming 0.2 s. A policy trained on the unshifted pairs from a
        lag-free operator repeats the current target and never leaves the start state.
        """
        if steps < 0:
            raise DimeError(f"action shift must be >= 0 transitions, got {steps}")
        if steps == 0:
            return self
        actions = self.actions.copy()
        for sl in self.episode_slices():
            idx = np.arange(sl.start, sl.stop)
            actions[idx] = self.actions[np.minimum(idx + steps, sl.stop - 1)]
        return Demonstrations(self.task, self.states, actions, self.episode, self.images, self.image_quality)

    def episode_slices(self) -> list[slice]:
        """One slice per episode into the arrays."""
        bounds = np.flatnonzero(np.diff(self.episode)) + 1
        edges = [0, *bounds.tolist(), len(self.episode)]
        return [slice(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True)]

    def save_npz(self, path: Path) -> None:
        """Write the arrays (and the task name, and the images' look with the images) to one compressed .npz."""
        extra = {} if self.images is None else {"images": self.images, "image_quality": np.array(self.image_quality)}
        np.savez_compressed(
            path, task=np.array(self.task), states=self.states, actions=self.actions, episode=self.episode, **extra
        )


def from_arrays(
    task: str,
    states: list[np.ndarray],
    actions: list[np.ndarray],
    images: list[np.ndarray | None] | None = None,
    image_quality: str = LEGACY_ROBOT_IMAGE_QUALITY,
) -> Demonstrations:
    """Concatenate per-episode arrays into one :class:`Demonstrations` (``image_quality``: the images' look)."""
    episode = np.concatenate([np.full(len(s), i, dtype=np.int64) for i, s in enumerate(states)])
    imgs = None
    if images is not None and all(im is not None and len(im) for im in images):
        imgs = np.concatenate(images)  # type: ignore[arg-type]
    return Demonstrations(
        task,
        np.concatenate(states).astype(np.float64),
        np.concatenate(actions).astype(np.float64),
        episode,
        imgs,
        image_quality,
    )


def _load_npz(path: Path, images: bool) -> Demonstrations:
    """Demonstrations from an ``.npz``: ``dime replay --export npz`` (``tasks`` per episode) or one with ``task``."""
    import zipfile

    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in ("states", "actions", "episode") if k not in z.files]
            if missing or not ({"task", "tasks"} & set(z.files)):
                need = ", ".join(missing or ["task (or tasks)"])
                raise DimeError(
                    f"{path}: not a demonstrations archive (no {need}; write one with dime replay --export npz)"
                )
            names = sorted({str(t) for t in np.atleast_1d(z["task"] if "task" in z.files else z["tasks"])})
            if len(names) != 1:
                raise DimeError(f"{path}: holds episodes of {len(names)} tasks ({', '.join(names)}); export one task")
            return Demonstrations(
                names[0],
                z["states"],
                z["actions"],
                z["episode"],
                z["images"] if images and "images" in z.files else None,
                str(z["image_quality"]) if "image_quality" in z.files else LEGACY_ROBOT_IMAGE_QUALITY,
            )
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as exc:
        raise DimeError(f"{path}: not a readable .npz archive ({type(exc).__name__})") from None


def load_demonstrations(
    path: Path, task: str | None = None, images: bool = True, threshold: float | None = None
) -> Demonstrations:
    """Demonstrations from a folder of ``.mcap`` episodes, one ``.mcap`` file, or an ``.npz`` export.

    ``threshold`` (episodes only) re-applies the 2 cm filter at another distance to the unfiltered 5 Hz stream
    (m; 0 keeps every sample); None takes the transitions as filtered when recorded.
    """
    path = Path(path)
    if path.suffix == ".npz" and path.is_file():
        demo = _load_npz(path, images)
    elif path.is_dir() or path.suffix == ".mcap":
        from dime_cli.learn.episodes_io import read_episode_folder

        demo = read_episode_folder(path, images=images, threshold=threshold)
    else:
        raise DimeError(f"{path}: expected a folder of .mcap episodes, an .mcap file or an .npz export")
    if task is not None and demo.task != task:
        raise DimeError(f"{path}: the episodes are of task '{demo.task}', not '{task}'")
    if len(demo.states) == 0:
        raise DimeError(f"{path}: no transitions in these episodes")
    return demo
