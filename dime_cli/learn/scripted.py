"""Scripted operators: one fingertip-waypoint gait per task, driving the same controller a human operator does.

They see only what a policy sees — the measured fingertips and the object position of the 15-d state — plus their
own clock, and they output fingertip targets (wrist frame, m) at the camera rate (30 Hz). Each gait is periodic
and re-anchors on the observed object position at the start of every cycle, so it corrects drift without knowing
the object's orientation. ``dime record --operator scripted`` runs them through the teleop loop and writes the same
MCAP episodes as a human, labelled ``operator=scripted``; :class:`ScriptedPolicy` also runs them as a policy, so
``dime eval --policy scripted`` measures their success rate with the learners' evaluator.

* **flip**: the three fingers swing up about their knuckles (an arc of constant knuckle-to-tip distance, shortened
  by ``curl``) past vertical, which tips the block over onto the palm, then come back down; a block still far
  from the palm centre gets another swing.
* **spin**: index, middle and ring fingertips sweep counter-clockwise through the pegs' circle on the reachable
  (-x) side of the knob, a third of a period apart, and return below the pegs.
* **rotate**: alternating pushes form a counter-clockwise couple on the cube: the ring finger pushes the front face
  near its +y end towards -x, the thumb pushes the back face near its -y end towards +x; the push depths are
  shifted in proportion to the cube's offset from the palm centre so that the cube stays centred.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dime_cli.errors import ConfigError
from dime_cli.learn.policy import Observation, Policy, read_npz, save_npz

if TYPE_CHECKING:
    from dime_cli.teleop.session import Operator


def _bump(u: float) -> float:
    """0 -> 1 -> 0 over u in [0, 1], flat-topped (a push that dwells at its deepest point)."""
    return float(np.clip(math.sin(math.pi * min(max(u, 0.0), 1.0)) * 1.4, 0.0, 1.0))


class Gait(ABC):
    """A task's scripted fingertip trajectory: a function of time and the observation."""

    def __init__(self, home: np.ndarray, object_position: np.ndarray) -> None:
        self.home = home.copy()
        self.anchor = object_position.copy()

    @abstractmethod
    def targets(self, t: float, obs: Observation) -> np.ndarray:
        """Fingertip targets (4, 3) at time ``t`` (s since the episode start)."""


@dataclass
class FlipGait(Gait):
    """Swing the fingers up about the knuckles until the block turns over onto the palm."""

    knuckle_x: float = 0.015
    """x of the fingers' knuckle (MCP flexion) axis in the wrist frame (m), a constant of the Allegro hand."""
    swing_deg: float = 130.0
    """Angle of the fingertips about the knuckle axis at the top of a swing (degrees; 0 = along +x)."""
    curl: float = 0.8
    """Knuckle-to-fingertip distance during the swing, as a fraction of the starting one."""
    up_s: float = 0.5
    """Seconds to swing up."""
    hold_s: float = 0.5
    """Seconds held at the top."""
    down_s: float = 1.5
    """Seconds to come back down."""
    rest_s: float = 0.7
    """Seconds at rest before the next swing."""
    landed_radius: float = 0.02
    """A block within this in-plane distance of the palm centre (m), lying flat, needs no further swing."""
    palm_centre: tuple[float, float] = (-0.015, 0.0)
    """Palm centre (x, y) in the wrist frame (m)."""

    def __init__(self, home: np.ndarray, object_position: np.ndarray, **params: Any) -> None:
        Gait.__init__(self, home, object_position)
        for k, v in params.items():
            setattr(self, k, v)
        self._cycle = -1
        self._active = True

    def targets(self, t: float, obs: Observation) -> np.ndarray:
        period = self.up_s + self.hold_s + self.down_s + self.rest_s
        cycle, tc = int(t // period), t % period
        if cycle != self._cycle:  # decide at each cycle start from the observed block position
            self._cycle = cycle
            p = obs.object_position
            landed = math.hypot(p[0] - self.palm_centre[0], p[1] - self.palm_centre[1]) < self.landed_radius
            self._active = not (landed and p[2] < 0.03)
        tips = self.home.copy()
        radius0 = np.hypot(self.home[:3, 0] - self.knuckle_x, self.home[:3, 2])
        start = np.arctan2(self.home[:3, 2], self.home[:3, 0] - self.knuckle_x)
        top = math.radians(self.swing_deg)
        if not self._active or tc >= self.up_s + self.hold_s + self.down_s:
            return tips
        if tc < self.up_s:
            g = tc / self.up_s
        elif tc < self.up_s + self.hold_s:
            g = 1.0
        else:
            g = 1.0 - (tc - self.up_s - self.hold_s) / self.down_s
        angle = start + (top - start) * g
        radius = radius0 * (1.0 - (1.0 - self.curl) * min(1.0, 2 * g))
        tips[:3, 0] = self.knuckle_x + radius * np.cos(angle)
        tips[:3, 2] = radius * np.sin(angle)
        return tips


@dataclass
class SpinGait(Gait):
    """Three fingertips sweeping counter-clockwise through the knob's pegs."""

    hub: tuple[float, float, float] = (0.08, 0.0, 0.115)
    """The knob's hub in the wrist frame (m), a fixed part of the scene."""
    radius: float = 0.045
    """Radius of the pegs' circle (m)."""
    sweep_z: float = 0.097
    """Fingertip height while sweeping (m): at the pegs, under the prongs."""
    return_z: float = 0.05
    """Fingertip height on the way back (m): well below the pegs."""
    span_deg: float = 25.0
    """Each sweep covers its centre angle +- this (degrees)."""
    centres_deg: tuple[float, float, float] = (235.0, 180.0, 125.0)
    """Centre angles of the index, middle and ring sweeps about the hub (degrees, 0 = +x)."""
    period: float = 1.5
    """Seconds per sweep cycle."""
    phases: tuple[float, float, float] = (0.5, 0.6, 0.9)
    """Ends of the sweep, the descent and the return, as fractions of the cycle (the rest is the ascent)."""

    def __init__(self, home: np.ndarray, object_position: np.ndarray, **params: Any) -> None:
        Gait.__init__(self, home, object_position)
        for k, v in params.items():
            setattr(self, k, v)

    def _point(self, deg: float, z: float) -> np.ndarray:
        a = math.radians(deg)
        return np.array([self.hub[0] + self.radius * math.cos(a), self.hub[1] + self.radius * math.sin(a), z])

    def _finger(self, centre: float, f: float) -> np.ndarray:
        lo, hi, span = self.return_z, self.sweep_z, self.span_deg
        a, b, c = self.phases
        if f < a:  # sweep through the pegs
            return self._point(centre - span + 2 * span * f / a, hi)
        if f < b:  # straight down, clear of the pegs
            return self._point(centre + span, hi + (lo - hi) * (f - a) / (b - a))
        if f < c:  # back underneath them
            return self._point(centre + span - 2 * span * (f - b) / (c - b), lo)
        return self._point(centre - span, lo + (hi - lo) * (f - c) / (1.0 - c))  # straight up

    def targets(self, t: float, obs: Observation) -> np.ndarray:
        f = (t % self.period) / self.period
        tips = self.home.copy()
        for finger, centre in enumerate(self.centres_deg):
            tips[finger] = self._finger(centre, (f + finger / 3.0) % 1.0)
        return tips


@dataclass
class RotateGait(Gait):
    """Alternating ring-finger and thumb pushes: a counter-clockwise couple on the cube, kept centred."""

    period: float = 1.6
    """Seconds per cycle (ring push in the first half, thumb push in the second)."""
    ring_offset: float = 0.02
    """The ring finger pushes this far (m) towards +y from the cube's centre line."""
    thumb_offset: float = 0.02
    """The thumb pushes this far (m) towards -y from the cube's centre line."""
    thumb_offset_odd: float | None = 0.03
    """On odd cycles the thumb pushes at this offset instead (m): varying the contact breaks the stalls where one
    push undoes the other at one orientation of the cube (None: always ``thumb_offset``)."""
    depth: float = 0.035
    """How far (m) each push goes past first contact with a face aligned to the axes (deep: a cube turned by
    30-45 degrees presents its edge much nearer its centre)."""
    max_depth: float = 0.05
    """Largest push depth after centring (m)."""
    centring: float = 1.0
    """Push depth added per metre of the cube's x offset from the palm centre (m/m)."""
    approach_s: float = 1.0
    """Seconds to bring the two fingers from the home pose to their start points (from above)."""
    half_size: float = 0.0225
    """Half the cube's edge (m)."""
    tip_radius: float = 0.012
    """Fingertip radius (m)."""
    palm_x: float = -0.03
    """x the cube is kept at (m): 1.5 cm behind the palm centre, so that a turned cube's corner clears the middle
    finger's knuckle."""
    front_z: float = -0.002
    """Height of the front finger's push above the cube's centre (m)."""
    thumb_z: float = -0.002
    """Height of the thumb's push above the cube's centre (m)."""
    direction: int = 1
    """+1: counter-clockwise (ring finger at the front's +y end, thumb at the back's -y end); -1: clockwise
    (index finger at the front's -y end, thumb at the back's +y end)."""

    def __init__(self, home: np.ndarray, object_position: np.ndarray, **params: Any) -> None:
        Gait.__init__(self, home, object_position)
        for k, v in params.items():
            setattr(self, k, v)
        self._cycle = -1

    def targets(self, t: float, obs: Observation) -> np.ndarray:
        cycle, f = int(t // self.period), (t % self.period) / self.period
        if cycle != self._cycle:
            self._cycle, self.anchor = cycle, obs.object_position.copy()
        c = self.anchor
        ex = c[0] - self.palm_x
        d_ring = float(np.clip(self.depth + self.centring * ex, 0.0, self.max_depth))
        d_thumb = float(np.clip(self.depth - self.centring * ex, 0.0, self.max_depth))
        s_ring, s_thumb = (_bump(2 * f), 0.0) if f < 0.5 else (0.0, _bump(2 * f - 1))
        if t < self.approach_s:
            s_ring = s_thumb = 0.0
        clear = self.half_size + self.tip_radius + 0.02
        side = 1.0 if self.direction >= 0 else -1.0
        finger = 2 if self.direction >= 0 else 0  # ring or index
        front = np.array([c[0] + clear - (0.02 + d_ring) * s_ring, c[1] + side * self.ring_offset,
                          c[2] + self.front_z])
        thumb_offset = self.thumb_offset if self.thumb_offset_odd is None or cycle % 2 == 0 else self.thumb_offset_odd
        thumb = np.array([c[0] - clear + (0.02 + d_thumb) * s_thumb, c[1] - side * thumb_offset,
                          c[2] + self.thumb_z])
        tips = self.home.copy()
        if t < self.approach_s:  # come in from above, so neither finger lands on the cube
            g = min(1.0, 2 * t / self.approach_s)
            lift = np.array([0.0, 0.0, 0.04 * min(1.0, 2 * (1 - t / self.approach_s))])
            front = self.home[finger] + (front + lift - self.home[finger]) * g
            thumb = self.home[3] + (thumb + lift - self.home[3]) * g
        tips[finger], tips[3] = front, thumb
        return tips


GAITS: dict[str, type[Gait]] = {"flip": FlipGait, "spin": SpinGait, "rotate": RotateGait}
"""The scripted gait of each task."""


class ScriptedPolicy(Policy):
    """A task's scripted operator as a policy: it keeps its own clock, one tick per call at ``rate_hz``."""

    kind = "scripted"

    def __init__(self, task: str, rate_hz: float = 30.0, params: dict[str, Any] | None = None) -> None:
        if task not in GAITS:
            raise ConfigError(f"no scripted operator for task '{task}' (have: {', '.join(GAITS)})")
        self.task, self.rate_hz, self.params = task, float(rate_hz), dict(params or {})
        self.reset()

    def reset(self) -> None:
        """Start the gait again at the next observation."""
        self._gait: Gait | None = None
        self._tick = 0

    def act(self, observation: Observation) -> np.ndarray:
        """The gait's fingertip targets for this tick."""
        self.check(observation)
        if self._gait is None:
            self._gait = GAITS[self.task](observation.fingertips, observation.object_position, **self.params)
        t = self._tick / self.rate_hz
        self._tick += 1
        return self._gait.targets(t, observation)

    def save(self, path: Path) -> None:
        """Write the task, rate and gait parameters."""
        save_npz(path, self.kind, self.task, {"rate_hz": self.rate_hz, "params": self.params}, {})

    @classmethod
    def load(cls, path: Path) -> ScriptedPolicy:
        """Read a file written by :meth:`save`."""
        meta, _ = read_npz(path, cls.kind)
        return cls(meta["task"], meta["config"]["rate_hz"], meta["config"]["params"])


def gait_defaults(task: str) -> dict[str, Any]:
    """The default parameters of a task's gait (for the docs and ``--help``)."""
    if task not in GAITS:
        raise ConfigError(f"no scripted operator for task '{task}' (have: {', '.join(GAITS)})")
    cls = GAITS[task]
    return {name: getattr(cls, name) for name in cls.__dataclass_fields__}


def scripted_operator(task: str, params: dict[str, Any] | None = None) -> Operator:
    """A teleop-session operator (``dime record --operator scripted``): targets from the observed 15-d state."""
    policy = ScriptedPolicy(task, 30.0, params)

    def operator(session: Any, frame: Any) -> np.ndarray:
        if session.frame_index == 0:
            policy.reset()
        policy.rate_hz = float(getattr(session.source, "fps", 30.0) or 30.0)
        data = session.sim.data
        state = np.concatenate([session.sim.fingertips().reshape(12), session.task.object_position(data)])
        return policy.act(Observation(state, task))

    return operator
