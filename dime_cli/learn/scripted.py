"""Scripted operators: one fingertip-waypoint gait per task, driving the same controller a human operator does.

They see only what a policy sees — the measured fingertips and the object position of the 15-d state — plus their
own clock, and they output fingertip targets (wrist frame, m) at the camera rate (30 Hz). Each gait is periodic
and re-anchors on the observed object position at the start of every cycle, so it corrects drift without knowing
the object's orientation. ``dime record --operator scripted`` runs them through the teleop loop and writes the same
MCAP episodes as a human, labelled ``operator=scripted``; :class:`ScriptedPolicy` also runs them as a policy, so
``dime eval --policy scripted`` measures their success rate with the learners' evaluator.

* **flip**: the three fingers swing up about their knuckles (an arc of constant knuckle-to-tip distance, shortened
  by ``curl``) past vertical, which tips the block over onto the palm, then come back down; at the start of each
  swing it reads the observed block's sideways offset and shifts the fingertips against it while they carry the
  block (the swing alone lands it where it lay in y); a block still far from the palm centre gets another swing.
* **spin**: the middle finger pushes the knob's pegs round counter-clockwise, one stroke per peg: from the observed
  knob angle it picks the peg ahead of its reach, moves under a point 50 degrees behind it, rises, pushes along the
  pegs' circle to the end of its reach and drops back under the pegs. The path is straight between knots 0.2 s
  apart, so a policy acting at 5 Hz with linearly streamed targets reproduces it corner for corner.
* **rotate**: alternating pushes form a counter-clockwise couple on the cube: the ring finger pushes the front face
  near its +y end towards -x, the thumb pushes the back face near its -y end towards +x; the push depths are
  shifted in proportion to the cube's offset from the palm centre so that the cube stays centred.
"""

from __future__ import annotations

import cmath
import dataclasses
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dime_cli.fields import config_options, field_docs
from dime_cli.learn.policy import POLICIES, Observation, Policy, read_npz, save_npz
from dime_cli.registry import Registry


def _bump(u: float) -> float:
    """0 -> 1 -> 0 over u in [0, 1], flat-topped (a push that dwells at its deepest point)."""
    return float(np.clip(math.sin(math.pi * min(max(u, 0.0), 1.0)) * 1.4, 0.0, 1.0))


class Gait(ABC):
    """A task's scripted fingertip trajectory: a function of time and the observation."""

    def __init__(self, home: np.ndarray, object_position: np.ndarray, **params: Any) -> None:
        self.home = home.copy()
        self.anchor = object_position.copy()
        for name, value in config_options(type(self).__name__, type(self), params).items():
            setattr(self, name, value)

    @abstractmethod
    def targets(self, t: float, obs: Observation) -> np.ndarray:
        """Fingertip targets (4, 3) at time ``t`` (s since the episode start)."""


GAITS: Registry[type[Gait]] = Registry("gait")
"""The scripted gait of each task, by task name."""


@GAITS.register("flip")
@dataclass
class FlipGait(Gait):
    """Swing the fingers up about the knuckles, shifted sideways against the observed block's offset, until the
    block turns over onto the palm centre."""

    knuckle_x: float = 0.015
    """x of the fingers' knuckle (MCP flexion) axis in the wrist frame (m), a constant of the Allegro hand."""
    swing_deg: float = 130.0
    """Angle of the fingertips about the knuckle axis at the top of a swing (degrees; 0 = along +x). Kept at 130
    with ``curl`` 0.8: 145 with 0.9 lands 2 more blocks of 40 (seeds 0-39), but its wider action box lets the random
    baseline (uniform targets in the demonstrations' box) flip and land 4 of 40 (1 of 40 in this one's x-z box)."""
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
    aim_gain: float = 4.0
    """Sideways shift of the three fingertips' targets during a swing, per metre of the observed block's offset from
    the palm centre line (m/m, towards the line), read at the start of each swing. The swing turns the block about
    the knuckle line, so without a shift it lands where it lay in y (measured: within 1 mm); fingertips shifted
    sideways while they carry it move the landing by about a third of their shift (3 cm of shift, 1 cm nearer
    the line), so 4 brings a block that lay 1 to 3 cm off the line to within about 1.5 cm of it. Tuned on seeds
    0-39 with the +-3 cm reset: the gait succeeds 36/40 with it, 10/20 (seeds 0-19) without; with the shift capped
    at 3 or 4 cm instead of 6, 34/40 (145-degree swing)."""
    max_aim: float = 0.06
    """Largest sideways shift of the fingertips' targets (m); the fingers' abduction limits (+-0.47 rad) stop the
    fingertips themselves at about 3-4 cm."""

    def __init__(self, home: np.ndarray, object_position: np.ndarray, **params: Any) -> None:
        Gait.__init__(self, home, object_position, **params)
        self._cycle = -1
        self._active = True
        self._aim = 0.0

    def targets(self, t: float, obs: Observation) -> np.ndarray:
        period = self.up_s + self.hold_s + self.down_s + self.rest_s
        cycle, tc = int(t // period), t % period
        if cycle != self._cycle:  # decide at each cycle start from the observed block position
            self._cycle = cycle
            p = obs.object_position
            landed = math.hypot(p[0] - self.palm_centre[0], p[1] - self.palm_centre[1]) < self.landed_radius
            self._active = not (landed and p[2] < 0.03)
            offset = self.aim_gain * (self.palm_centre[1] - p[1])
            self._aim = float(np.clip(offset, -self.max_aim, self.max_aim))
        tips = self.home.copy()
        radius0 = np.hypot(self.home[:3, 0] - self.knuckle_x, self.home[:3, 2])
        start = np.arctan2(self.home[:3, 2], self.home[:3, 0] - self.knuckle_x)
        top = math.radians(self.swing_deg)
        if not self._active:
            return tips
        if tc >= self.up_s + self.hold_s + self.down_s:  # the fingers down: back onto their lines
            tips[:3, 1] += self._aim * max(0.0, 1.0 - 2 * (tc - self.up_s - self.hold_s - self.down_s) / self.rest_s)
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
        # Sideways while up, and kept there until the fingers are down, so the block is let go where it was aimed.
        tips[:3, 1] += self._aim * (g if tc < self.up_s else 1.0)
        return tips


@GAITS.register("spin")
@dataclass
class SpinGait(Gait):
    """The middle fingertip pushes the knob's pegs counter-clockwise, one stroke per peg, each stroke planned from
    the observed knob angle; straight segments between knots on the 5 Hz grid."""

    hub: tuple[float, float, float] = (0.08, 0.0, 0.115)
    """The knob's hub in the wrist frame (m), a fixed part of the scene."""
    radius: float = 0.045
    """Radius of the pegs' circle (m): the fingertip pushes along it."""
    low_radius: float = 0.03
    """Radius (m) of the path back under the pegs: the middle finger reaches every angle of a stroke there at
    ``low_z``, which it does not on the pegs' circle."""
    push_z: float = 0.097
    """Fingertip height while pushing (m): at the pegs, under the prongs."""
    low_z: float = 0.065
    """Fingertip height between strokes (m): the pad's top 6 mm under the pegs' lowest points."""
    step_s: float = 0.2
    """Time between two knots (s): the paper's 5 Hz transitions, so that 5 Hz samples hold every corner."""
    behind_deg: float = 50.0
    """The fingertip rises this far (degrees about the hub) behind the peg it pushes: 2 cm clear of it, so that a
    policy that misjudges the knob angle by up to about 25 degrees still rises clear of the peg."""
    rise_from_deg: float = 100.0
    """Lowest rise angle (degrees about the hub, 0 = +x, counter-clockwise); the finger rises behind the peg
    whose rise angle falls in the 120 degrees from here, so there is always exactly one, and even the furthest
    (at 270 degrees) is still pushed 10 degrees before the stroke ends."""
    end_deg: float = 255.0
    """Angle at which every stroke ends (degrees about the hub): the end of the middle finger's reach."""
    push_step_deg: float = 40.0
    """Largest angle between two knots of a stroke (degrees): 3.1 cm along the circle, so that the measured
    fingertip, which lags its target, still moves more than the 2 cm filter's threshold between two samples and
    the filter keeps nearly every corner (at 30 degrees it dropped a fifth of them)."""
    finger: int = 1
    """The finger that pushes (0 index, 1 middle, 2 ring); the others hold the home pose."""
    lead_deg: float = 20.0
    """How far (degrees about the hub) the pushed peg's centre runs ahead of the fingertip's target when the stroke
    ends: the 12 mm pad and the 7 mm peg touch at 19 mm (a chord of 24 degrees on the 45 mm circle), less the
    fingertip's lag behind its target (measured: the knob stopped 7 degrees short at 24). A stroke that is to leave
    the peg at angle a ends the fingertip's target at a - lead."""
    final_drop: float = 0.006
    """The stroke that is to leave the knob at its goal (one that ends before ``end_deg``) pushes this much (m)
    lower on the pegs than the others. Its states then differ from those of a stroke that runs on to the end of
    reach, so a nearest-neighbour policy near the goal copies a stroke that stops there (with the same height on
    every stroke, INN copied a stroke that ran on and overshot: 3/20 on seeds 0-19; 6 mm lower, 8/20; 10 mm lower,
    5/20). 6 mm keeps the pad on the peg's lower half, above its end."""
    done_deg: float = 2.5
    """Closer than this to the goal (degrees), the finger makes no further stroke and waits under the pegs."""
    gather_deg: float = 20.0
    """The goal point is the mean of those the observations tell while the knob is more than this far (degrees)
    from it: each observed vector tells the goal (the reset draws it), with the tracker's noise, and the mean of a
    stroke's reports is closer than any one; nearer the goal, or past it, one vector tells its direction poorly."""

    def __init__(self, home: np.ndarray, object_position: np.ndarray, **params: Any) -> None:
        Gait.__init__(self, home, object_position, **params)
        self._plan: tuple[int, list[np.ndarray]] | None = None
        self._lift = 0.0
        self._goals = 0j

    def _see(self, obs: Observation) -> tuple[float, float]:
        """The knob's angle and the turn still to go (degrees, counter-clockwise) from the observed object entry:
        the hub plus the vector from the marked prong's goal point to its tip (``SpinTask.object_position``), at
        the knob's height (which sets the strokes' height).

        The vector r (e^(i tip) - e^(i goal)) has length 2 r sin(turn / 2), which gives the turn to the goal
        (the reset draws it, up to 180 degrees), and then its direction gives the goal point. The goal point is
        fixed, so the gait keeps the mean of the goal points its observations tell (``gather_deg``); the tip is
        the vector plus that point."""
        p = obs.object_position
        self._lift = float(p[2]) - self.hub[2]
        arm = complex(p[0] - self.hub[0], p[1] - self.hub[1])
        turn = 2.0 * math.asin(min(1.0, abs(arm) / (2.0 * self.radius)))
        if self._goals == 0 or math.degrees(turn) > self.gather_deg:
            # arm = r e^(i goal) (e^(-i turn) - 1): the goal point's direction is the vector's less the chord's
            self._goals += cmath.exp(1j * (cmath.phase(arm) - cmath.phase(cmath.exp(-1j * turn) - 1.0)))
        goal = self.radius * self._goals / abs(self._goals)
        knob = math.degrees(cmath.phase(arm + goal))
        return knob, (math.degrees(cmath.phase(goal)) - knob + 180.0) % 360.0 - 180.0

    def _point(self, deg: float, radius: float, z: float) -> np.ndarray:
        a = math.radians(deg)
        lift = self._lift
        return np.array([self.hub[0] + radius * math.cos(a), self.hub[1] + radius * math.sin(a), z + lift])

    def _stroke(self, obs: Observation, current: np.ndarray) -> list[np.ndarray]:
        """Knots from ``current``: under the rise point, up beside the pegs, along them to ``end_deg``, down."""
        knob, remaining = self._see(obs)
        if remaining < self.done_deg:  # at the goal: stay under the pegs
            return [current, self._point(self.end_deg, self.low_radius, self.low_z)]
        rise = (knob - self.behind_deg - self.rise_from_deg) % 120.0 + self.rise_from_deg
        peg = rise + self.behind_deg
        end = min(self.end_deg, peg + remaining - self.lead_deg)
        n = max(1, math.ceil((end - rise) / self.push_step_deg - 1e-9))
        z = self.push_z - (self.final_drop if end < self.end_deg else 0.0)
        push = [self._point(rise + (end - rise) * i / n, self.radius, z) for i in range(n + 1)]
        return [
            current,
            self._point(rise, self.low_radius, self.low_z),
            *push,
            self._point(end, self.low_radius, self.low_z),
        ]

    def targets(self, t: float, obs: Observation) -> np.ndarray:
        u = t / self.step_s
        k = int(math.floor(u + 1e-6))  # the knot interval; a stroke is planned at its start, from this observation
        g = min(1.0, max(0.0, u - k))
        tips = self.home.copy()
        f = self.finger
        if k == 0:  # the knob rests while the finger moves under the pegs: its reports tell the goal
            self._see(obs)
        start = self._point(self.end_deg, self.low_radius, self.low_z)
        if k == 0:  # from the home pose to where strokes end, under the pegs
            tips[f] = self.home[f] + (start - self.home[f]) * g
            return tips
        plan = self._plan or (1, self._stroke(obs, start))
        while k >= plan[0] + len(plan[1]) - 1:
            plan = (plan[0] + len(plan[1]) - 1, self._stroke(obs, plan[1][-1]))
        self._plan = plan
        a, b = plan[1][k - plan[0]], plan[1][k - plan[0] + 1]
        tips[f] = a + (b - a) * g
        return tips


@GAITS.register("rotate")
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
    centring: float = 0.5
    """Push depth added per metre of the cube's x offset from the palm centre (m/m). 0.5 since 2026-12-24: on the
    wide resets at 180 degrees, tuning seeds 4000-4119, it turns 103 of 120 cubes against 58 of 80 (seeds 4000-4079)
    with 1.0. Why is not established: with either, the failures are stalls and cubes pushed back past the thumb's reach
    (docs/learning.md)."""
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
        Gait.__init__(self, home, object_position, **params)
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
        front = np.array([c[0] + clear - (0.02 + d_ring) * s_ring, c[1] + side * self.ring_offset, c[2] + self.front_z])
        thumb_offset = self.thumb_offset if self.thumb_offset_odd is None or cycle % 2 == 0 else self.thumb_offset_odd
        thumb = np.array([c[0] - clear + (0.02 + d_thumb) * s_thumb, c[1] - side * thumb_offset, c[2] + self.thumb_z])
        tips = self.home.copy()
        if t < self.approach_s:  # come in from above, so neither finger lands on the cube
            g = min(1.0, 2 * t / self.approach_s)
            lift = np.array([0.0, 0.0, 0.04 * min(1.0, 2 * (1 - t / self.approach_s))])
            front = self.home[finger] + (front + lift - self.home[finger]) * g
            thumb = self.home[3] + (thumb + lift - self.home[3]) * g
        tips[finger], tips[3] = front, thumb
        return tips


@POLICIES.register("scripted")
class ScriptedPolicy(Policy):
    """A task's scripted operator as a policy: it keeps its own clock, one tick per call at ``rate_hz``."""

    kind = "scripted"

    def __init__(self, task: str, rate_hz: float = 30.0, params: dict[str, Any] | None = None) -> None:
        self.task, self.rate_hz, self.params = task, float(rate_hz), gait_params(task, params or {})
        self.reset()

    def reset(self) -> None:
        """Start the gait again at the next observation."""
        self._gait: Gait | None = None
        self._tick = 0

    def act(self, observation: Observation) -> np.ndarray:
        """The gait's fingertip targets for this tick."""
        self.check(observation)
        if self._gait is None:
            self._gait = GAITS.get(self.task)(observation.fingertips, observation.object_position, **self.params)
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


def gait_params(task: str, params: dict[str, Any]) -> dict[str, Any]:
    """``params`` checked against the fields of the task's gait and converted to their types (``dime eval --policy
    scripted --gait KEY=VALUE``, ``dime record --operator scripted --gait KEY=VALUE``); a task without a scripted
    operator, an unknown field or a value of the wrong kind is a ConfigError."""
    return config_options(f"the {task} gait", GAITS.get(task), params)


def gait_defaults(task: str) -> dict[str, Any]:
    """The default parameters of a task's gait (for the docs and ``--help``)."""
    cls = GAITS.get(task)
    return {f.name: f.default for f in dataclasses.fields(cls)}


def gait_fields(task: str) -> dict[str, tuple[Any, str]]:
    """Each parameter of a task's gait -> (default, meaning), as ``dime sim --task T --info`` lists them."""
    docs = field_docs(GAITS.get(task))
    return {name: (value, docs.get(name, "")) for name, value in gait_defaults(task).items()}
