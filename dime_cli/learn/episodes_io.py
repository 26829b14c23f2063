"""Read MCAP episodes into :class:`~dime_cli.learn.dataset.Demonstrations`: the filtered transitions and, for the
visual learners, the robot image each transition was recorded with (``robot_image_time`` names it)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from dime_cli.episodes import schema as S
from dime_cli.episodes.export import load_transitions
from dime_cli.episodes.messages import image_bytes
from dime_cli.episodes.reader import Episode
from dime_cli.errors import DimeError
from dime_cli.learn.dataset import Demonstrations, from_arrays
from dime_cli.render import LEGACY_ROBOT_IMAGE_QUALITY


def robot_images(episode: Episode, stamps: np.ndarray) -> np.ndarray | None:
    """RGB robot images (N, H, W, 3) for transition stamps (log time, ns); None when the episode has none."""
    if not episode.counts.get(S.ROBOT_IMAGE) or np.any(stamps < 0):
        return None
    wanted = {int(s) for s in stamps}
    by_time: dict[int, np.ndarray] = {}
    for t, msg in episode.messages(S.ROBOT_IMAGE):
        ns = episode.start_ns + int(round(t * 1e9))
        if ns in wanted:
            bgr = cv2.imdecode(np.frombuffer(image_bytes(msg), np.uint8), cv2.IMREAD_COLOR)
            if bgr is None:
                raise DimeError(f"{episode.path}: a {S.ROBOT_IMAGE} message is not a decodable JPEG")
            by_time[ns] = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    missing = wanted - set(by_time)
    if missing:
        raise DimeError(f"{episode.path}: {len(missing)} transitions name robot images that are not in the file")
    return np.stack([by_time[int(s)] for s in stamps])


def read_episode_folder(
    path: Path, images: bool = True, task: str | None = None, threshold: float | None = None
) -> Demonstrations:
    """The filtered transitions of every complete episode under ``path`` (a folder or one .mcap), in file order;
    ``threshold`` re-filters the unfiltered 5 Hz stream at another distance (m; 0 keeps every sample)."""
    episodes, transitions, _ = load_transitions(Path(path), threshold=threshold, task=task)
    tasks = {e.meta.get("task", "") for e in episodes}
    if len(tasks) != 1:
        raise DimeError(f"{path}: episodes of several tasks ({', '.join(sorted(tasks))}); give one task's folder")
    keep = [i for i, tr in enumerate(transitions) if len(tr)]
    imgs = None
    looks = {episodes[i].meta.get("robot_image_quality") or LEGACY_ROBOT_IMAGE_QUALITY for i in keep}
    if images:
        imgs = [robot_images(episodes[i], transitions[i].robot_image_time) for i in keep]
        if any(im is None for im in imgs):
            imgs = None
        elif len(looks) > 1:
            raise DimeError(
                f"{path}: robot images of several looks ({', '.join(sorted(looks))}: robot_image_quality); an image "
                "policy learns one look, give one look's episodes"
            )
    look = looks.pop() if len(looks) == 1 else LEGACY_ROBOT_IMAGE_QUALITY
    states = [transitions[i].states for i in keep]
    return from_arrays(tasks.pop(), states, [transitions[i].actions for i in keep], imgs, look)  # type: ignore[arg-type]
