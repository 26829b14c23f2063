"""The task interface: a scene object on the palm-up hand, its seeded reset, object state, rewards and predicates.

Every task scene is the hand scene of :func:`dime_cli.hand.model.scene_spec` (wrist frame == world frame: x along
the fingers, z out of the palm, up) plus a ``palm_centre`` site and the task's object. A :class:`Task` is built
once per model (:meth:`Task.build`), then reset with a seed and evaluated at every control step
(:meth:`Task.status`). Rewards are named terms scaled by the config; the dense terms are linear in the distance
between the object and its target pose, as in the paper.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import asdict, dataclass, fields
from typing import Any, ClassVar

import mujoco
import numpy as np

from dime_cli.errors import ConfigError, DimeError
from dime_cli.hand.description import HandDescription
from dime_cli.hand.model import HandIndex, compile_spec, scene_spec
from dime_cli.registry import Registry

PALM_CENTRE_SITE = "palm_centre"
"""Name of the site that marks the palm centre in every task scene."""
CLOSEUP_CAMERA = "closeup"
"""Camera every task scene adds: the palm and the object from the front right, above."""


@dataclass
class TaskConfig:
    """Settings every task shares: time limit, reward scales, drop rule and the held hand posture."""

    time_limit: float = 60.0
    """Seconds (simulated) from the reset within which success counts (the paper: one minute)."""
    position_scale: float = 10.0
    """Reward per metre of distance between the object and its target position (the ``position`` term)."""
    orientation_scale: float = 1.0
    """Reward per radian of rotation still missing to the target (the ``orientation`` term)."""
    success_bonus: float = 10.0
    """Reward added while the task is solved (the ``success`` term)."""
    drop_penalty: float = 10.0
    """Reward subtracted while the object is dropped (the ``dropped`` term)."""
    palm_centre: tuple[float, float, float] = (-0.015, 0.0, 0.0111)
    """Palm centre in the wrist frame (m): on the palm's contact surface (z = top of the Allegro palm's collision
    box), on the middle finger's line (y = 0), midway between the thumb base and the proximal finger joints (x)."""
    drop_height: float = -0.03
    """The object is dropped once its centre is below this wrist-frame height (m); the palm's back is at -0.03."""
    drop_radius: float = 0.15
    """The object is dropped once its centre is farther than this from the palm centre (m)."""
    posture: tuple[float, ...] | None = None
    """Joint angles (rad, command order) the hand starts in and holds; None: the task's own default."""
    hold_s: float = 0.5
    """Success must hold this long (simulated s, without a break) before it counts, as dime_env's "held for more
    than N steps": a cube knocked past 90 degrees that bounces back, or a block that tumbles through the landing
    zone, is not a success."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            numbers = value if isinstance(value, tuple) else (value,)
            if any(isinstance(x, float) and not math.isfinite(x) for x in numbers):
                raise ConfigError(f"task option '{f.name}' must be finite, got {value}")
        if self.time_limit <= 0:
            raise ConfigError(f"task option 'time_limit' must be > 0 s, got {self.time_limit}")
        if self.hold_s < 0:
            raise ConfigError(f"task option 'hold_s' must be >= 0 s, got {self.hold_s}")
        if len(self.palm_centre) != 3:
            raise ConfigError(f"task option 'palm_centre' must be 3 numbers (m), got {self.palm_centre}")


@dataclass(frozen=True)
class ObjectState:
    """The task object's state, as the recorder logs it and the learners observe it (wrist frame)."""

    position: np.ndarray
    """Object origin (3,) in m: the cube's or block's centre, the knob's hub centre."""
    quat: np.ndarray
    """Object orientation (4,) as a unit quaternion (w, x, y, z)."""
    angle: float
    """The task's progress angle (rad): rotate, accumulated in-plane rotation since the reset; spin, accumulated
    knob rotation since the reset; flip, tilt of the block's up axis away from the palm normal (0 up, pi flipped)."""
    velocity: np.ndarray
    """Linear velocity of the object origin (3,) in m/s."""


@dataclass(frozen=True)
class TaskStatus:
    """Everything a loop needs after one control step: predicates, reward terms and the object state."""

    time: float
    """Seconds since the reset (simulated)."""
    success: bool
    """The success rule has held for the config's ``hold_s`` without a break, within the time limit."""
    holding: bool
    """The success rule holds now (it may not yet have held for ``hold_s``)."""
    dropped: bool
    """The object has fallen off the hand."""
    timed_out: bool
    """The time limit has passed."""
    rewards: dict[str, float]
    """Named reward terms, already scaled, and their sum under ``total``."""
    state: ObjectState
    """The object state the predicates were evaluated on."""

    @property
    def done(self) -> bool:
        """The episode is over: solved, dropped or out of time."""
        return self.success or self.dropped or self.timed_out


def quat_rotation_vector(q_from: np.ndarray, q_to: np.ndarray) -> np.ndarray:
    """Rotation vector (axis * angle, world frame, rad) that takes orientation ``q_from`` to ``q_to``."""
    inv, rel, vec = np.zeros(4), np.zeros(4), np.zeros(3)
    mujoco.mju_negQuat(inv, q_from)
    mujoco.mju_mulQuat(rel, q_to, inv)
    if rel[0] < 0:  # the short way round
        rel = -rel
    mujoco.mju_quat2Vel(vec, rel, 1.0)
    return vec


def yaw_quat(yaw: float) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation by ``yaw`` rad about the wrist z axis."""
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


class Task(ABC):
    """One in-hand manipulation task on a palm-up hand; subclasses add the object and its rules."""

    name: ClassVar[str]
    """Registry name (``flip``, ``spin``, ``rotate``)."""
    config_type: ClassVar[type[TaskConfig]] = TaskConfig
    """The task's config dataclass."""
    object_body: ClassVar[str]
    """Name of the object's body in the scene."""

    def __init__(self, config: TaskConfig | None = None) -> None:
        self.config = config if config is not None else self.config_type()
        if not isinstance(self.config, self.config_type):
            raise ConfigError(f"task '{self.name}' needs a {self.config_type.__name__}, got {type(config).__name__}")
        self.model: mujoco.MjModel | None = None
        self.desc: HandDescription | None = None
        self._start_time = 0.0
        self._held_since: float | None = None

    # ---- what each task provides ----
    @abstractmethod
    def add_objects(self, spec: mujoco.MjSpec, desc: HandDescription) -> None:
        """Add the task's object (and any fixtures) to a hand scene."""

    @abstractmethod
    def randomize(self, data: mujoco.MjData, rng: np.random.Generator) -> None:
        """Place the object at a random initial pose within the config's bounds (qpos only)."""

    @abstractmethod
    def progress(self, data: mujoco.MjData) -> float:
        """The task's progress angle (rad, see :attr:`ObjectState.angle`); may update unwrapping trackers."""

    @abstractmethod
    def is_success(self, state: ObjectState) -> bool:
        """The success rule on an object state (the time limit is applied by :meth:`status`)."""

    @abstractmethod
    def is_dropped(self, state: ObjectState) -> bool:
        """The object has fallen off the hand."""

    def implied_by(self, main: Task) -> bool:
        """Whether this task can be judged on ``main``'s rollouts: both build the same scene with the same physics,
        drop rule and time limit, and an episode that succeeds at ``main`` has succeeded here no later. Then one
        rollout of ``main`` also gives this task's outcome (``RolloutJob.also``), the same as its own rollout would:
        a policy that does not see the goal acts alike until this task's episode ends. No, by default."""
        return False

    # ---- shared machinery ----
    def scene_spec(self, desc: HandDescription) -> mujoco.MjSpec:
        """The hand scene with the palm-centre site and this task's object."""
        spec = scene_spec(desc)
        palm = spec.body(desc.palm_body)
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, np.asarray(desc.wrist_in_palm, dtype=float))
        # The palm body's frame is the wrist frame rotated by wrist_in_palm; the site is placed in the palm frame.
        pos = rot.reshape(3, 3) @ np.asarray(self.config.palm_centre, dtype=float)
        palm.add_site(
            name=PALM_CENTRE_SITE,
            pos=pos.tolist(),
            quat=list(desc.wrist_in_palm),
            size=[0.004, 0, 0],
            rgba=[0.2, 0.9, 0.3, 0.8],
            group=4,
        )
        # A closer view than the hand scene's cameras, on the palm and the object (the default of `dime sim`).
        spec.worldbody.add_camera(
            name=CLOSEUP_CAMERA, pos=[0.246, -0.198, 0.259], xyaxes=[0.676, 0.737, 0, -0.427, 0.392, 0.814], fovy=45
        )
        self.add_objects(spec, desc)
        return spec

    def build(self, desc: HandDescription) -> mujoco.MjModel:
        """Compile this task's scene for a hand and bind the task to the compiled model."""
        model = compile_spec(self.scene_spec(desc))
        self.bind(model, desc)
        return model

    def bind(self, model: mujoco.MjModel, desc: HandDescription) -> None:
        """Look up the object and palm-centre addresses in a model compiled from :meth:`scene_spec`."""
        self.model, self.desc = model, desc
        self.hand = HandIndex(model, desc)
        self.body_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, self.object_body)
        self.palm_site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, PALM_CENTRE_SITE)
        if self.body_id < 0 or self.palm_site < 0:
            raise DimeError(f"the model is not a '{self.name}' scene: build it with make_task('{self.name}').build()")
        self._scratch = mujoco.MjData(model)
        self._nominal_mass = float(model.body_mass[self.body_id])
        self._nominal_inertia = model.body_inertia[self.body_id].copy()

    def set_object_mass(self, mass: float) -> None:
        """Set the object's mass (kg), its inertia scaled from the built scene's (the shape is unchanged); absolute,
        so a reset depends on its seed only, never on the resets before it."""
        model = self._bound()[0]
        model.body_mass[self.body_id] = mass
        model.body_inertia[self.body_id] = self._nominal_inertia * (mass / self._nominal_mass)

    def posture(self) -> np.ndarray:
        """Hand joint angles the task starts in and holds (rad, command order)."""
        desc = self._bound()[1]
        q = np.asarray(self.config.posture if self.config.posture is not None else self.default_posture(desc))
        if q.shape != (desc.n_joints,):
            raise ConfigError(f"task option 'posture' must be {desc.n_joints} joint angles, got {q.size}")
        return np.clip(q, self.hand.range[:, 0], self.hand.range[:, 1])

    def default_posture(self, desc: HandDescription) -> np.ndarray:
        """The posture used when the config gives none: the hand's home pose."""
        return np.asarray(desc.home, dtype=float)

    def reset(self, data: mujoco.MjData, seed: int | None = None) -> ObjectState:
        """Reset the scene: hand at the posture, at rest, object at a seeded random pose; the same seed repeats."""
        model, _ = self._bound()
        mujoco.mj_resetData(model, data)
        data.qpos[self.hand.qpos] = self.posture()
        self.randomize(data, np.random.default_rng(seed))
        # The model's derived constants (subtree masses, which gravity uses, inverse weights) follow the masses and
        # joint parameters the reset drew; they are computed at qpos0, in a scratch data, so ``data`` is untouched.
        mujoco.mj_setConst(model, self._scratch)
        mujoco.mj_forward(model, data)
        self.reset_trackers(data)
        return self.object_state(data)

    def options(self) -> dict[str, Any]:
        """Every field of this task's config: what an episode records as its ``task_options``, the whole config,
        so that a default changed later does not change what a recorded episode was."""
        return asdict(self.config)

    @property
    def success_rule(self) -> str:
        """The success rule in words, with this config's numbers (shown by ``dime sim --info``)."""
        return (self.__doc__ or self.name).strip()

    def held(self) -> str:
        """The hold clause of the success rule, in words."""
        return f", held for {self.config.hold_s:g} s without a break"

    def reset_ranges(self) -> dict[str, str]:
        """Every randomized quantity of the reset, with its range in words (``dime sim --info``)."""
        return {}

    def reset_trackers(self, data: mujoco.MjData) -> None:
        """Start the clock and the progress count from now (called by :meth:`reset`; call it again after letting
        the object settle to measure the episode from there)."""
        self._start_time = float(data.time)
        self._held_since = None

    def palm_centre(self, data: mujoco.MjData) -> np.ndarray:
        """The palm centre (3,) in the wrist frame (m)."""
        return data.site_xpos[self.palm_site].copy()

    def target_position(self, data: mujoco.MjData) -> np.ndarray:
        """Where the object's origin should end up (3,), wrist frame (m); the reward measures the distance to it."""
        return self.palm_centre(data)

    def target_angle(self) -> float:
        """The progress angle (rad) at which the rotation part of the target is reached."""
        return 0.0

    def object_state(self, data: mujoco.MjData) -> ObjectState:
        """Position, orientation, progress angle and velocity of the object (wrist frame)."""
        self._bound()
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(self.model, data, mujoco.mjtObj.mjOBJ_BODY, self.body_id, vel, 0)
        return ObjectState(
            position=data.xpos[self.body_id].copy(),
            quat=data.xquat[self.body_id].copy(),
            angle=float(self.progress(data)),
            velocity=vel[3:].copy(),
        )

    def object_position(self, data: mujoco.MjData) -> np.ndarray:
        """The object's 3 entries of the learners' 15-d state (wrist frame, m)."""
        return data.xpos[self._bound_id()].copy()

    def errors(self, data: mujoco.MjData, state: ObjectState) -> tuple[float, float]:
        """Distance to the target pose: position (m) and rotation still missing (rad, >= 0)."""
        position = float(np.linalg.norm(state.position - self.target_position(data)))
        return position, max(0.0, self.target_angle() - state.angle)

    def rewards(self, data: mujoco.MjData, state: ObjectState, success: bool, dropped: bool) -> dict[str, float]:
        """Named reward terms, scaled by the config, and their ``total``; dense terms are linear in distance."""
        c = self.config
        position, rotation = self.errors(data, state)
        terms = {
            "position": -c.position_scale * position,
            "orientation": -c.orientation_scale * rotation,
            "success": c.success_bonus if success else 0.0,
            "dropped": -c.drop_penalty if dropped else 0.0,
        }
        terms["total"] = sum(terms.values())
        return terms

    def status(self, data: mujoco.MjData) -> TaskStatus:
        """Evaluate the task now; call it every control step so the progress trackers see every motion."""
        state = self.object_state(data)
        elapsed = float(data.time) - self._start_time
        timed_out = elapsed > self.config.time_limit
        dropped = self.is_dropped(state)
        holding = (not timed_out) and (not dropped) and self.is_success(state)
        if not holding:
            self._held_since = None
        elif self._held_since is None:
            self._held_since = elapsed
        held = self._held_since
        success = holding and held is not None and elapsed - held >= self.config.hold_s - 1e-9
        return TaskStatus(
            time=elapsed,
            success=success,
            holding=holding,
            dropped=dropped,
            timed_out=timed_out,
            rewards=self.rewards(data, state, success, dropped),
            state=state,
        )

    def _dropped_off_hand(self, state: ObjectState) -> bool:
        """The shared drop rule of the free objects: below the drop height or too far from the palm centre."""
        c = self.config
        far = np.linalg.norm(state.position - np.asarray(c.palm_centre)) > c.drop_radius
        return bool(state.position[2] < c.drop_height or far)

    def _bound(self) -> tuple[mujoco.MjModel, HandDescription]:
        if self.model is None or self.desc is None:
            raise DimeError(f"task '{self.name}' is not built yet: call build(desc) first")
        return self.model, self.desc

    def _bound_id(self) -> int:
        self._bound()
        return self.body_id


def check_rotation_goal(target_angle_deg: float, direction: int) -> None:
    """Validate the options of an accumulated-rotation goal (rotate, spin)."""
    if target_angle_deg <= 0:
        raise ConfigError(f"task option 'target_angle_deg' must be > 0 degrees, got {target_angle_deg}")
    if direction not in (-1, 0, 1):
        raise ConfigError(f"task option 'direction' must be -1, 0 or 1, got {direction}")


def check_range(name: str, bounds: tuple[float, ...]) -> None:
    """Validate a (low, high) reset range option."""
    if len(bounds) != 2 or not bounds[0] <= bounds[1]:
        raise ConfigError(f"task option '{name}' must be 2 numbers (low, high) with low <= high, got {bounds}")


def free_joint_qpos(model: mujoco.MjModel, joint: str) -> slice:
    """The 7 qpos entries (position, quaternion) of a free joint."""
    jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint)
    if jid < 0 or model.jnt_type[jid] != mujoco.mjtJoint.mjJNT_FREE:
        raise DimeError(f"the scene has no free joint '{joint}'")
    adr = int(model.jnt_qposadr[jid])
    return slice(adr, adr + 7)


def lower_onto_hand(
    model: mujoco.MjModel, data: mujoco.MjData, body_id: int, qpos: slice, gap: float = 5e-4, top: float = 0.15
) -> None:
    """Lower a free body straight down onto what lies under it (hand or floor), leaving ``gap`` of air.

    The hand's posture must already be in ``data.qpos``. Bisection on the height with MuJoCo's own collision
    detection (so only real collision geometry counts): the object starts at rest on the hand, never inside it.
    """

    def touching(z: float) -> bool:
        data.qpos[qpos.start + 2] = z
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)
        c = data.contact
        bodies = model.geom_bodyid
        return bool(np.any((bodies[c.geom1[: data.ncon]] == body_id) | (bodies[c.geom2[: data.ncon]] == body_id)))

    if touching(top):
        raise DimeError(
            f"cannot place '{mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body_id)}': "
            f"it touches the hand even at z = {top} m"
        )
    # Step down in 2 mm (thinner than any object or finger link, so nothing is skipped), then bisect.
    hi = top
    while not touching(hi - 0.002):
        hi -= 0.002
        if hi < -0.5:
            raise DimeError("nothing under the object to rest on")
    lo = hi - 0.002
    for _ in range(20):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if touching(mid) else (lo, mid)
    data.qpos[qpos.start + 2] = hi + gap


TASKS: Registry[type[Task]] = Registry("task")
"""Registered tasks by name; each task module registers its class (``@TASKS.register("flip")``)."""
