"""Rolling latency statistics for the live status panel and the teleop benchmark."""

from __future__ import annotations

import time
from collections import deque
from contextlib import contextmanager

import numpy as np

STAGES = ("capture", "model", "retarget", "ik", "control", "render", "record")
"""The teleop loop's stages, in pipeline order."""


class StageTimer:
    """Per-stage durations (s), a rolling window for the panel and every sample for the final summary."""

    def __init__(self, window: int = 90) -> None:
        self.recent: dict[str, deque[float]] = {s: deque(maxlen=window) for s in STAGES}
        self.all: dict[str, list[float]] = {s: [] for s in STAGES}
        self.frame_stamps: deque[float] = deque(maxlen=window)

    @contextmanager
    def time(self, stage: str):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.add(stage, time.perf_counter() - t0)

    def add(self, stage: str, seconds: float) -> None:
        self.recent[stage].append(seconds)
        self.all[stage].append(seconds)

    def tick_frame(self) -> None:
        self.frame_stamps.append(time.perf_counter())

    def fps(self) -> float:
        """Frames per second over the rolling window."""
        if len(self.frame_stamps) < 2:
            return 0.0
        span = self.frame_stamps[-1] - self.frame_stamps[0]
        return (len(self.frame_stamps) - 1) / span if span > 0 else 0.0

    def summary(self, recent: bool = False) -> dict[str, tuple[float, float, int]]:
        """Stage -> (median ms, p99 ms, samples) for the stages that ran."""
        source = self.recent if recent else self.all
        out = {}
        for stage, samples in source.items():
            if samples:
                ms = np.asarray(samples) * 1e3
                out[stage] = (float(np.median(ms)), float(np.percentile(ms, 99)), len(ms))
        return out
