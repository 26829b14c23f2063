"""Per-stage timing of a keypoint model over a sequence of frames (for ``dime bench teleop``)."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from dime_cli.perception.model import KeypointModel


@dataclass
class ModelProfile:
    """What a keypoint model did on each frame of a run."""

    stage_ms: dict[str, np.ndarray] = field(default_factory=dict)
    """Stage name -> (frames,) milliseconds; a stage skipped on a frame (the detector while tracking) is 0."""
    hands: int = 0
    """Frames that yielded a hand."""
    frames: int = 0
    """Frames processed."""

    def runs(self, stage: str) -> int:
        """Frames on which ``stage`` ran (took any time)."""
        return int((self.stage_ms[stage] > 0).sum())

    def median(self, stage: str, ran_only: bool = False) -> float:
        """Median ms of a stage, over all frames or only those it ran on."""
        return float(np.median(self._values(stage, ran_only)))

    def p99(self, stage: str, ran_only: bool = False) -> float:
        """99th-percentile ms of a stage."""
        return float(np.percentile(self._values(stage, ran_only), 99))

    def _values(self, stage: str, ran_only: bool) -> np.ndarray:
        values = self.stage_ms[stage]
        if ran_only:
            values = values[values > 0]
        if values.size == 0:
            raise ValueError(f"stage {stage!r} never ran")
        return values


def profile_model(model: KeypointModel, frames: Iterable[np.ndarray], warmup: bool = True) -> ModelProfile:
    """Run ``model`` over BGR frames from a reset state and record its per-stage timings for every frame.

    With ``warmup`` the first frame is processed once beforehand (and the model reset), so one-off
    initialisation inside the inference engine is not counted as a detector call.
    """
    frames = list(frames)
    if warmup and frames:
        model.process(frames[0])
    model.reset()
    records: list[dict[str, float]] = []
    hands = 0
    for image in frames:
        hands += model.process(image) is not None
        records.append(model.timings)
    stages = sorted({name for rec in records for name in rec})
    stage_ms = {name: np.array([rec.get(name, 0.0) for rec in records]) for name in stages}
    return ModelProfile(stage_ms=stage_ms, hands=hands, frames=len(frames))
