"""Smoothing of fingertip targets: a One-Euro filter per coordinate and a per-step change clip.

The One-Euro filter (Casiez, Roussel and Vogel, CHI 2012) is a first-order low-pass whose cutoff rises with the
signal's speed: ``cutoff = min_cutoff + beta * |speed|``. At rest it removes the keypoint model's jitter; while a
finger moves the cutoff is high and the lag small. For a first-order filter sampled every dt the steady lag on a
ramp is ``(1 - a) / a`` samples with ``a = 1 / (1 + 1 / (2 pi cutoff dt))``, one frame when the cutoff reaches
``1 / (2 pi dt)`` (4.8 Hz at 30 Hz). The defaults reach it from 5 cm/s of fingertip speed, slower than any
deliberate finger motion, so moving fingers lag by at most one frame (tested).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass
class FilterConfig:
    """Settings of the target smoothing."""

    one_euro: bool = True
    """Apply the One-Euro filter (off: raw targets, still step-clipped)."""
    min_cutoff: float = 1.0
    """Cutoff at rest (Hz): lower removes more jitter from a still hand."""
    beta: float = 80.0
    """Cutoff increase per unit speed (Hz per m/s): higher lags less while moving."""
    d_cutoff: float = 1.0
    """Cutoff of the speed estimate (Hz)."""
    max_step: float = 0.02
    """Largest change of one fingertip target between two frames (m); a jump is spread over several frames."""
    rate: float = 30.0
    """Frame rate assumed when frames carry no time stamps (Hz)."""


def _alpha(cutoff: float, dt: float) -> float:
    return 1.0 / (1.0 + 1.0 / (2.0 * math.pi * cutoff * dt))


class OneEuroFilter:
    """One-Euro filter over an array of independent coordinates."""

    def __init__(self, min_cutoff: float = 1.0, beta: float = 80.0, d_cutoff: float = 1.0) -> None:
        self.min_cutoff, self.beta, self.d_cutoff = min_cutoff, beta, d_cutoff
        self._x: np.ndarray | None = None
        self._dx: np.ndarray | None = None

    def reset(self, x: np.ndarray | None = None) -> None:
        """Forget the history (start from ``x`` when given)."""
        self._x = None if x is None else np.array(x, dtype=float)
        self._dx = None if x is None else np.zeros_like(self._x)

    def __call__(self, x: np.ndarray, dt: float) -> np.ndarray:
        """Filter one sample taken ``dt`` seconds after the previous one."""
        x = np.asarray(x, dtype=float)
        if self._x is None or self._dx is None:
            self.reset(x)
            return x.copy()
        dt = max(dt, 1e-6)
        dx = (x - self._x) / dt
        self._dx = self._dx + _alpha(self.d_cutoff, dt) * (dx - self._dx)
        cutoff = self.min_cutoff + self.beta * np.abs(self._dx)
        a = 1.0 / (1.0 + 1.0 / (2.0 * np.pi * cutoff * dt))
        self._x = self._x + a * (x - self._x)
        return self._x.copy()


def clip_step(previous: np.ndarray, target: np.ndarray, max_step: float) -> np.ndarray:
    """Move each row of ``previous`` towards ``target`` by at most ``max_step`` (Euclidean, per row)."""
    delta = np.asarray(target, dtype=float) - previous
    norm = np.linalg.norm(delta, axis=-1, keepdims=True)
    scale = np.minimum(1.0, max_step / np.maximum(norm, 1e-12))
    return previous + delta * scale


def ramp_lag(config: FilterConfig, speed: float, seconds: float = 1.0) -> float:
    """Steady lag (in frames) of the filter on a ramp of ``speed`` m/s sampled at ``config.rate``."""
    f = OneEuroFilter(config.min_cutoff, config.beta, config.d_cutoff)
    dt = 1.0 / config.rate
    n = int(seconds * config.rate)
    x = speed * dt * np.arange(n)
    y = np.array([f(np.array([v]), dt)[0] for v in x])
    return float((x[-1] - y[-1]) / (speed * dt))


def jerk(targets: np.ndarray, dt: float = 1.0 / 30.0) -> float:
    """Mean magnitude of the third time difference of a (T, ...) trajectory, per coordinate (m/s^3)."""
    t = np.asarray(targets, dtype=float)
    if len(t) < 4:
        return 0.0
    d3 = np.diff(t, n=3, axis=0) / dt**3
    return float(np.mean(np.abs(d3)))
