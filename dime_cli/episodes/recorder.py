"""The recorder interface the teleop loop talks to, the episode's description, and episode file names.

The loop calls the ``log_*`` methods from any thread; they copy their arguments and return at once (a few
microseconds). :class:`~dime_cli.episodes.writer.EpisodeWriter` writes MCAP on a background thread;
:class:`NullRecorder` records nothing, so the loop has one code path whether or not it records.
"""

from __future__ import annotations

import re
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from dime_cli.control.backend import JointState
from dime_cli.episodes import schema as S
from dime_cli.episodes.transitions import DEFAULT_HZ, DEFAULT_THRESHOLD
from dime_cli.perception.types import HandLandmarks
from dime_cli.rates import CONTROL_HZ, TARGET_HZ

PART_SUFFIX = ".part"
"""An episode being written is ``NAME.mcap.part``; it becomes ``NAME.mcap`` when it is closed cleanly."""


@dataclass
class EpisodeMeta:
    """What an episode is: written as the ``dime.episode`` metadata record at its start."""

    task: str
    """Task name (rotate, flip, spin)."""
    task_options: dict[str, Any] = field(default_factory=dict)
    """Options the task was made with (JSON-serializable)."""
    seed: int | None = None
    """Seed of the task's reset; replay needs it."""
    operator: str = "human"
    """``human`` (teleoperated) or ``scripted``."""
    calibration: str = ""
    """Calibration profile name."""
    calibration_file: Path | None = None
    """The profile file itself; attached to the episode."""
    backend: str = "mujoco"
    """``mujoco`` or ``can``."""
    hand: str = "allegro_right"
    """Hand description name."""
    joint_names: tuple[str, ...] = ()
    """Joint names in command order (stored with /hand/joint_states)."""
    camera_hz: float = TARGET_HZ
    """Nominal camera rate."""
    control_hz: float = CONTROL_HZ
    """Control-loop rate."""
    transition_hz: float = DEFAULT_HZ
    """Rate of the demonstration transitions (the paper: 5 Hz)."""
    filter_threshold: float = DEFAULT_THRESHOLD
    """The 2 cm filter's threshold (m): summed fingertip displacement since the last kept sample."""
    source: str = ""
    """Frame source (camera index, video or landmark file) or the scripted policy."""
    retargeter: str = ""
    """Retargeter used (planar, 3d)."""
    clock_origin: float = 0.0
    """Backend time (s) at the episode start (informational): the ``t`` passed to ``log_*`` is seconds since the
    episode start on the backend's clock, i.e. backend time minus this."""
    start_time: datetime | None = None
    """Wall-clock start (UTC); now when None."""
    robot_image_quality: str = ""
    """Render look of the episode's robot images (``full``, ``smooth`` or ``flat``; '' when it has none)."""
    extra: dict[str, str] = field(default_factory=dict)
    """Further string key/values for the metadata record."""

    def record(self, version: str) -> dict[str, str]:
        """The ``dime.episode`` metadata record (string values)."""
        import json

        start = self.start_time or datetime.now(UTC)
        out = {
            "format": S.FORMAT_NAME,
            "format_version": str(S.FORMAT_VERSION),
            "task": self.task,
            "task_options": json.dumps(self.task_options, sort_keys=True, default=str),
            "seed": "" if self.seed is None else str(int(self.seed)),
            "operator": self.operator,
            "calibration": self.calibration,
            "calibration_attachment": self.calibration_file.name if self.calibration_file else "",
            "backend": self.backend,
            "hand": self.hand,
            "joint_names": json.dumps(list(self.joint_names)),
            "camera_hz": repr(float(self.camera_hz)),
            "control_hz": repr(float(self.control_hz)),
            "transition_hz": repr(float(self.transition_hz)),
            "filter_threshold_m": repr(float(self.filter_threshold)),
            "software_version": version,
            "start_time": start.astimezone(UTC).isoformat(),
            "start_time_ns": str(int(round(start.timestamp() * 1e9))),
            "clock_origin_s": repr(float(self.clock_origin)),
            "source": self.source,
            "retargeter": self.retargeter,
            "robot_image_quality": self.robot_image_quality,
        }
        return out | {str(k): str(v) for k, v in self.extra.items()}


@dataclass(frozen=True)
class EpisodeSummary:
    """What closing an episode reports."""

    path: Path
    """The episode file (``.mcap``; still ``.mcap.part`` when it could not be finalized)."""
    status: str
    """Outcome status (success, timeout, operator, disk_full, error, discarded, ...)."""
    duration: float
    """Seconds between the first and the last message."""
    frames_raw: int
    """5 Hz transitions before the 2 cm filter."""
    frames_kept: int
    """Transitions the filter kept."""
    messages: int
    """Messages written."""
    dropped_messages: int
    """Messages dropped because the write queue was full."""
    size: int
    """File size in bytes."""
    error: str | None = None
    """A one-line error when the episode could not be written completely, else None."""


class Recorder(ABC):
    """Where the teleop loop sends what happens during an episode.

    The interface is :meth:`log`, :meth:`close`, :meth:`discard` and :attr:`error`; the ``log_*`` methods are typed
    conveniences over :meth:`log` that copy their arguments, so the caller may reuse its arrays.
    """

    @abstractmethod
    def log(self, topic: str, t: float, payload: Any) -> None:
        """Queue one sample of ``topic`` at ``t`` (s since the episode start, backend clock). Never blocks or raises."""

    @abstractmethod
    def close(self, outcome: Mapping[str, Any] | None = None) -> EpisodeSummary | None:
        """End the episode, writing ``outcome`` (status, success, ...); waits for the writer to finish."""

    @abstractmethod
    def discard(self) -> None:
        """End the episode and delete what was written of it."""

    @property
    @abstractmethod
    def error(self) -> str | None:
        """A one-line error once writing failed (disk full, ...), else None; the loop may show it."""

    def log_camera(self, t: float, jpeg: bytes) -> None:
        """An operator-camera frame, JPEG-encoded (see :func:`encode_jpeg`)."""
        self.log(S.CAMERA, t, bytes(jpeg))

    def log_landmarks(self, t: float, landmarks: HandLandmarks | None) -> None:
        """The hand-keypoint model's output for a frame (None: no hand)."""
        self.log(S.LANDMARKS, t, landmarks)

    def log_targets(self, t: float, tips: np.ndarray) -> None:
        """Fingertip targets (4, 3), wrist frame, m; ``t`` = the control step at which they take effect (replay
        applies them there)."""
        self.log(S.TARGETS, t, np.array(tips, dtype=float).reshape(4, 3))

    def log_joint_state(self, t: float, state: JointState) -> None:
        """One control-rate joint state."""
        self.log(
            S.JOINT_STATES,
            t,
            (np.array(state.q, dtype=float), np.array(state.dq, dtype=float), np.array(state.tau, dtype=float)),
        )

    def log_fingertips(self, t: float, tips: np.ndarray) -> None:
        """Measured fingertips (4, 3), wrist frame, m."""
        self.log(S.TIPS, t, np.array(tips, dtype=float).reshape(4, 3))

    def log_object(self, t: float, pos: np.ndarray, quat: np.ndarray, angle: float | None = None) -> None:
        """Object position (3,), orientation (w, x, y, z) and the knob angle (rad) for spin."""
        self.log(
            S.OBJECT,
            t,
            (
                np.array(pos, dtype=float).reshape(3),
                np.array(quat, dtype=float).reshape(4),
                None if angle is None else float(angle),
            ),
        )

    def log_status(self, t: float, status: Mapping[str, Any]) -> None:
        """Task status: ``reward``, ``terms`` (dict of named terms), ``success``, ``dropped``, extra keys."""
        self.log(S.STATUS, t, dict(status))

    def log_robot_image(self, t: float, jpeg: bytes) -> None:
        """A rendered (or real) robot image, JPEG-encoded."""
        self.log(S.ROBOT_IMAGE, t, bytes(jpeg))

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        self.close({"status": "error" if exc_type else "closed"})


class NullRecorder(Recorder):
    """Records nothing (the loop's "not recording" case)."""

    def log(self, topic: str, t: float, payload: Any) -> None:
        return None

    def close(self, outcome: Mapping[str, Any] | None = None) -> EpisodeSummary | None:
        return None

    def discard(self) -> None:
        return None

    @property
    def error(self) -> str | None:
        return None


class TeeRecorder(Recorder):
    """Sends every sample to a primary recorder (the episode file) and to others (a live view); the episode's end,
    its error and its summary are the primary's."""

    def __init__(self, primary: Recorder, *others: Recorder) -> None:
        self.primary, self.others = primary, others

    def log(self, topic: str, t: float, payload: Any) -> None:
        self.primary.log(topic, t, payload)
        for other in self.others:
            other.log(topic, t, payload)

    def close(self, outcome: Mapping[str, Any] | None = None) -> EpisodeSummary | None:
        return self.primary.close(outcome)

    def discard(self) -> None:
        self.primary.discard()

    @property
    def error(self) -> str | None:
        return self.primary.error


def encode_jpeg(image_bgr: np.ndarray, quality: int = 80) -> bytes:
    """JPEG bytes of a BGR uint8 image (OpenCV), for :meth:`Recorder.log_camera` and ``log_robot_image``."""
    import cv2

    ok, buf = cv2.imencode(".jpg", image_bgr, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ValueError("OpenCV could not JPEG-encode the image")
    return buf.tobytes()


def part_path(path: Path) -> Path:
    """Where an episode is written until it is closed: ``NAME.mcap.part``."""
    return path.with_name(path.name + PART_SUFFIX)


def episode_path(directory: Path, task: str, when: datetime | None = None) -> Path:
    """A new, unused episode path ``DIR/<task>-YYYYmmdd-HHMMSS-NNN.mcap`` (sorts by time; never an existing one)."""
    if not re.fullmatch(r"[A-Za-z0-9_.-]+", task):
        raise ValueError(f"task name '{task}' must be letters, digits, '_', '.' or '-'")
    stamp = (when or datetime.now()).strftime("%Y%m%d-%H%M%S")
    directory = Path(directory)
    n = 0
    while True:
        p = directory / f"{task}-{stamp}-{n:03d}.mcap"
        if not p.exists() and not part_path(p).exists():
            return p
        n += 1
