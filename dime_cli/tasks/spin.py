"""Spin: a three-pronged knob on a fixed vertical hinge above the fingers (ROBEL-like), turned by the fingertips.

The paper's rule: success at 120 degrees of rotation within a minute; here each reset draws its goal turn around
120 degrees (``target_noise_deg``) and the knob has to stay at it (``tolerance_deg``, ``hold_s``), as ROBEL's
randomised valve task. The rotation is the hinge angle since the reset; MuJoCo does not wrap hinge angles, so it
accumulates over whole turns. The knob hangs from a fixed mount above the hand with its hub on the wrist z axis
through ``knob_position``; a peg hangs down from the end of each prong, so curled fingertips can push the pegs
sideways.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from dime_cli.errors import ConfigError
from dime_cli.hand.description import HandDescription
from dime_cli.tasks.base import TASKS, ObjectState, Task, TaskConfig, check_range, check_rotation_goal

MARKER_SITE = "knob_marker"
"""Site at the tip of the knob's marked (red) prong; where it is against where the goal leaves it is the knob's entry
in the 15-d state (:meth:`SpinTask.object_position`)."""


@dataclass
class SpinConfig(TaskConfig):
    """Settings of the spin task (plus the shared :class:`TaskConfig` fields)."""

    time_limit: float = 10.0
    """Seconds (simulated) from the reset within which success counts. The paper gave its human operators a minute; the
    scripted operator turns the knob 120 degrees in about 4 s, and a failing episode costs the whole limit, so the
    benchmark's 10 s keeps 50 trials per cell affordable on a small machine (raise it with
    ``dime sim --option time_limit=60``)."""
    hold_s: float = 1.0
    """Success has to hold this long (s): longer than the knob rests between two strokes (the finger drops under
    the pegs, moves back and rises: 0.6-0.8 s), so a knob that passes its goal between strokes is no success, only
    one left there. At 0.5 s, replaying one demonstration's strokes open loop succeeded on 20-25% of the tuning
    seeds by resting in the goal's band between two strokes."""
    position_scale: float = 0.0
    """Reward per metre (the knob cannot move from its hinge, so the position term is off)."""
    target_angle_deg: float = 120.0
    """Rotation to reach (degrees), the middle of the drawn goals (``target_noise_deg``); the paper: 120."""
    target_noise_deg: float = 30.0
    """Reset: the turn to reach is uniform within ``target_angle_deg`` +-this (degrees), drawn per reset as ROBEL's
    randomised valve task (DClawTurnRandom) draws its goal. With one goal, replaying one demonstration's strokes
    open loop turned the knob to it whenever the pegs started near that demonstration's (22% of the table's
    trials). Measured on tuning seeds 5000-5039 with 30 demonstrations recorded for each range (and the 1 s hold):
    +-20 let a replay that always turns about 118 degrees succeed on 22%; +-30 holds the replays of demonstrations
    0-3 to 10-20% (random 0%, the scripted operator 100%); +-40, replay 8-18%, but INN fell to 8% (28% at +-30). At most
    180 - ``target_angle_deg``: the state's vector tells a turn still to go up to 180 degrees."""
    direction: int = 0
    """Which way counts: +1 counter-clockwise about wrist z (seen from above), -1 clockwise, 0 either way."""
    knob_position: tuple[float, float, float] = (0.08, 0.0, 0.115)
    """Centre of the knob's hub in the wrist frame (m): above the middle finger, the prongs' pegs 1 cm above the
    fingertips at the home pose."""
    prong_length: float = 0.045
    """Distance from the hinge axis to each prong's peg (m)."""
    peg_length: float = 0.025
    """Length of the peg hanging down from each prong's end (m)."""
    knob_mass: float = 0.03
    """Mass of the whole knob (kg)."""
    damping_range: tuple[float, float] = (0.02, 0.05)
    """Reset: the hinge's viscous damping (N m s/rad) is uniform in this range. ROBEL's valve is damped so that it
    stops where the fingers leave it: a flick does not spin it on."""
    friction_range: tuple[float, float] = (0.01, 0.03)
    """Reset: the hinge's dry friction (N m) is uniform in this range: a fingertip has to press a peg with 0.2-0.7 N
    along the pegs' circle to turn the knob, so brushing past a peg (random finger motion) does not turn it."""
    tolerance_deg: float = 5.0
    """Success: the turn is within +-this of the reset's goal (degrees), as ROBEL's valve-turning tasks end at a
    goal angle: overshooting fails too, so the operator has to watch the knob and stop it at the goal."""
    height_noise: float = 0.015
    """Reset: the knob's mount is raised or lowered by up to +-this (m): a valve set up anew for each session. The
    fingertip has to push at the pegs' height, which only the observed marker (its z) tells; an open-loop stroke at
    the wrong height passes under the pegs or runs into the prongs."""
    angle_noise_deg: float = 60.0
    """Reset: the knob's angle is uniform within +-this (degrees). The three prongs are alike, so a knob turned by
    120 degrees is the same knob: +-60 gives every start the pegs can have, each once, and so defeats an open-loop
    stroke sequence as much as +-180 does. It also keeps the marked prong's goal within one 120-degree sector: with
    +-180 two physically identical starts put the marker (and the state) 120 or 240 degrees apart, and a nearest
    neighbour among 30 demonstrations finds a third as many alike."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_rotation_goal(self.target_angle_deg, self.direction)
        if len(self.knob_position) != 3:
            raise ConfigError(f"task option 'knob_position' must be 3 numbers (m), got {self.knob_position}")
        if min(self.prong_length, self.peg_length, self.knob_mass) <= 0:
            raise ConfigError("task options 'prong_length', 'peg_length' (m) and 'knob_mass' (kg) must be > 0")
        if not 0 <= self.target_noise_deg < self.target_angle_deg:
            raise ConfigError(
                f"task option 'target_noise_deg' must be in [0, target_angle_deg), got {self.target_noise_deg}"
            )
        if self.target_noise_deg > 0 and self.target_angle_deg + self.target_noise_deg > 180:
            raise ConfigError(
                "task options 'target_angle_deg' + 'target_noise_deg' must be <= 180 degrees when goals are drawn "
                f"(the state tells a turn to go up to 180), got {self.target_angle_deg} + {self.target_noise_deg}"
            )
        if not 0 < self.tolerance_deg < self.target_angle_deg - self.target_noise_deg:
            raise ConfigError(
                "task option 'tolerance_deg' must be in (0, target_angle_deg - target_noise_deg), "
                f"got {self.tolerance_deg}"
            )
        check_range("damping_range", self.damping_range)
        check_range("friction_range", self.friction_range)
        if self.angle_noise_deg < 0 or self.height_noise < 0:
            raise ConfigError("task options 'angle_noise_deg' and 'height_noise' (m) must be >= 0")


@TASKS.register("spin")
class SpinTask(Task):
    """A three-pronged knob on a fixed hinge, to be spun by the fingertips."""

    name = "spin"
    config_type = SpinConfig
    object_body = "knob"
    config: SpinConfig

    def __init__(self, config: SpinConfig | None = None) -> None:
        super().__init__(config)
        self._target = math.radians(self.config.target_angle_deg)
        """This reset's goal turn (rad); the middle of the range until the first reset."""

    @property
    def success_rule(self) -> str:
        c = self.config
        way = {0: "either way", 1: "counter-clockwise", -1: "clockwise"}[c.direction]
        return (
            f"the knob's turn since the reset is the reset's goal{self._goal_words()} +- {c.tolerance_deg:g} degrees "
            f"({way})"
            f"{self.held()}, "
            f"within {c.time_limit:g} s"
        )

    def _goal_words(self) -> str:
        c = self.config
        if c.target_noise_deg == 0:
            return f" ({c.target_angle_deg:g})"
        return f" (uniform in {c.target_angle_deg:g} +- {c.target_noise_deg:g})"

    def reset_ranges(self) -> dict[str, str]:
        c = self.config
        return {
            "knob angle (deg)": f"0 +- {c.angle_noise_deg:g}",
            "goal turn (deg)": f"{c.target_angle_deg:g} +- {c.target_noise_deg:g}",
            "knob height (m)": f"{c.knob_position[2]:g} +- {c.height_noise:g}",
            "hinge damping (N m s/rad)": f"{c.damping_range[0]:g} .. {c.damping_range[1]:g}",
            "hinge friction (N m)": f"{c.friction_range[0]:g} .. {c.friction_range[1]:g}",
        }

    def add_objects(self, spec: mujoco.MjSpec, desc: HandDescription) -> None:
        c = self.config
        x, y, z = c.knob_position
        hub, prong, peg = 0.012, 0.006, 0.007
        # The mount is scenery: a post from the hinge up to a bar, neither of which the fingers can touch.
        mount = {"contype": 0, "conaffinity": 0, "rgba": [0.55, 0.55, 0.6, 1]}
        spec.worldbody.add_geom(
            name="knob_post",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            fromto=[x, y, z + 0.012, x, y, z + 0.08],
            size=[0.006, 0, 0],
            **mount,
        )
        spec.worldbody.add_geom(
            name="knob_bar",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=[x, y - 0.1, z + 0.08],
            size=[0.012, 0.1, 0.006],
            **mount,
        )
        body = spec.worldbody.add_body(name="knob", pos=[x, y, z])
        body.add_joint(
            name="knob_hinge",
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=[0, 0, 1],
            damping=[c.damping_range[0], 0, 0],
            frictionloss=c.friction_range[0],
            armature=1e-5,
        )
        part = c.knob_mass / 7  # hub, three prongs, three pegs
        body.add_geom(
            name="knob_hub",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[hub, 0.008, 0],
            mass=part,
            rgba=[0.8, 0.8, 0.8, 1],
        )
        for k in range(3):
            a = 2 * math.pi * k / 3
            end = [c.prong_length * math.cos(a), c.prong_length * math.sin(a)]
            colour = [0.85, 0.2, 0.15, 1] if k == 0 else [0.8, 0.8, 0.8, 1]
            body.add_geom(
                name=f"knob_prong{k}",
                type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                fromto=[0, 0, 0, *end, 0],
                size=[prong, 0, 0],
                mass=part,
                rgba=colour,
            )
            body.add_geom(
                name=f"knob_peg{k}",
                type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                fromto=[*end, 0, *end, -c.peg_length],
                size=[peg, 0, 0],
                mass=part,
                rgba=colour,
                friction=[1.0, 0.005, 1e-4],
                condim=3,
            )
        body.add_site(name=MARKER_SITE, pos=[c.prong_length, 0, 0], size=[0.004, 0, 0], rgba=[1, 0.2, 0.1, 1])

    def bind(self, model: mujoco.MjModel, desc: HandDescription) -> None:
        super().bind(model, desc)
        joint = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "knob_hinge")
        self.hinge_qpos = int(model.jnt_qposadr[joint])
        self.marker_site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, MARKER_SITE)
        self.hinge_dof = int(model.jnt_dofadr[joint])
        self._start_angle = 0.0
        mount = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("knob_post", "knob_bar")]
        self._mount = [(g, float(model.geom_pos[g, 2])) for g in mount]

    def randomize(self, data: mujoco.MjData, rng: np.random.Generator) -> None:
        c, model = self.config, self._bound()[0]
        data.qpos[self.hinge_qpos] = math.radians(rng.uniform(-c.angle_noise_deg, c.angle_noise_deg))
        self._start_angle = float(data.qpos[self.hinge_qpos])
        model.dof_damping[self.hinge_dof] = rng.uniform(*c.damping_range)
        model.dof_frictionloss[self.hinge_dof] = rng.uniform(*c.friction_range)
        lift = rng.uniform(-c.height_noise, c.height_noise)
        model.body_pos[self.body_id, 2] = c.knob_position[2] + lift
        for g, z in self._mount:
            model.geom_pos[g, 2] = z + lift
        # Drawn last, so that a seed's start, hinge and height are the ones it drew before goals were drawn.
        self._target = math.radians(c.target_angle_deg + rng.uniform(-c.target_noise_deg, c.target_noise_deg))

    def reset_trackers(self, data: mujoco.MjData) -> None:
        super().reset_trackers(data)
        self._start_angle = float(data.qpos[self.hinge_qpos])

    def knob_angle(self, data: mujoco.MjData) -> float:
        """The hinge angle (rad, unwrapped, counter-clockwise about wrist z) in the scene's own zero."""
        return float(data.qpos[self.hinge_qpos])

    def progress(self, data: mujoco.MjData) -> float:
        turned = self.knob_angle(data) - self._start_angle
        return abs(turned) if self.config.direction == 0 else self.config.direction * turned

    def target_angle(self) -> float:
        """This reset's goal turn (rad): ``target_angle_deg`` +- ``target_noise_deg``, drawn by the reset."""
        return self._target

    def target_position(self, data: mujoco.MjData) -> np.ndarray:
        return data.xpos[self.body_id].copy()

    def goal_angle(self) -> float:
        """The hinge angle (rad) at which the knob meets its goal: the start turned by this reset's goal turn,
        counter-clockwise unless ``direction`` is -1 (with 0, either way counts; the goal point is the
        counter-clockwise one, the way the scripted operator turns it)."""
        way = -1.0 if self.config.direction == -1 else 1.0
        return self._start_angle + way * self.target_angle()

    def object_position(self, data: mujoco.MjData) -> np.ndarray:
        """The knob's 3 entries of the 15-d state: the hub plus the vector from the marked prong's goal position
        to its tip (x, y), at the knob's height (z).

        A policy has to know both where the pegs are and how far the knob still has to turn; the tip alone tells
        only the first (the same tip is the start of one episode and the goal of another). The vector from the
        goal point to the tip carries both: its length is the angle still to turn (2 r sin(remaining / 2)), its
        direction the pegs' phase; it is the hub itself at the goal. A real set-up knows its goal (the experimenter
        sets it) and tracks the marker, so the tracker's noise is the marker's."""
        self._bound()
        g, r = self.goal_angle(), self.config.prong_length
        # hub + (tip - goal point), where goal point = hub + r (cos g, sin g) at the tip's height
        return data.site_xpos[self.marker_site] - np.array([r * math.cos(g), r * math.sin(g), 0.0])

    def errors(self, data: mujoco.MjData, state: ObjectState) -> tuple[float, float]:
        # The orientation error is the distance to the goal angle either side: overshooting costs as much.
        position, _ = super().errors(data, state)
        return position, abs(self.target_angle() - state.angle)

    def is_success(self, state: ObjectState) -> bool:
        return abs(state.angle - self.target_angle()) <= math.radians(self.config.tolerance_deg)

    def is_dropped(self, state: ObjectState) -> bool:
        return False  # the knob is held by its hinge: it cannot fall off the hand
