"""Flip: a rectangular block lying across the slightly curled fingers, to be turned over onto the palm centre.

The paper's rule: success when the block has flipped and lands within 2 cm of the palm's centre within a minute.
Here "flipped" means the block's up axis (its body z, up at the reset) now points at least ``flip_angle_deg``
away from the palm normal; "lands within 2 cm" means its centre is within ``success_radius`` of the palm-centre
site, measured in the palm plane, while it rests (speed below ``rest_speed``) on the hand.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from dime_cli.errors import ConfigError
from dime_cli.hand.description import HandDescription
from dime_cli.tasks.base import (
    TASKS,
    ObjectState,
    Task,
    TaskConfig,
    check_range,
    free_joint_qpos,
    lower_onto_hand,
    yaw_quat,
)


@dataclass
class FlipConfig(TaskConfig):
    """Settings of the flip task (plus the shared :class:`TaskConfig` fields)."""

    time_limit: float = 10.0
    """Seconds (simulated) from the reset within which success counts. The paper gave its human operators a minute; the
    scripted operator lands the block in about 2 s, and a failing episode costs the whole limit, so the benchmark's
    10 s keeps 50 trials per cell affordable on a small machine (raise it with
    ``dime sim --option time_limit=60``)."""
    block_size: tuple[float, float, float] = (0.05, 0.09, 0.01)
    """Full extents of the block (m) along wrist x, y, z at the reset: it lies across the three fingers. Thin
    enough that fingers curled past vertical tip it over their knuckles (a thicker block stands up and stays). Its
    length along x is not drawn per reset: the block lands with its near edge against the knuckles, so its centre
    lands half a length behind them (measured 3.5, 5 and 6.5 cm: 2.4, 3.0 and 3.6 cm behind the wrist origin,
    1.5 cm behind the palm centre at 5 cm); a block over about 6 cm lands outside the 2 cm circle, and no finger can
    push a block on the palm forwards (the thumb reaches x = -5 cm at palm height), so longer blocks would be
    resets no policy solves, and shorter ones only land nearer the centre."""
    block_mass: float = 0.04
    """Mass of the block (kg)."""
    friction: float = 0.8
    """Sliding friction coefficient of the block."""
    start_x: float = 0.06
    """Reset: nominal x of the block's centre (m), over the proximal and medial finger links."""
    flip_angle_deg: float = 161.8
    """Turned over and flat: the block's up axis points at least this far (degrees) from the palm normal; 161.8 is
    dime_env's alignment (the up axis against the downward normal) >= 0.95."""
    success_radius: float = 0.02
    """Landed: the block's centre is within this in-plane distance (m) of the palm centre (the paper: 2 cm)."""
    rest_speed: float = 0.05
    """Resting: the block's centre moves slower than this (m/s)."""
    position_noise: tuple[float, float] = (0.012, 0.03)
    """Reset: the block's centre is uniform within +-these (m) of (start_x, 0) in x and y. y (+-3 cm): a person
    lays the block across the fingers up to 3 cm off the middle finger's line, where it still lies on the middle
    finger and one neighbour (the 9 cm block spans +-4.5 cm, the fingers are 4.35-5.5 cm apart). The swing turns
    the block about the knuckle line, so it lands where it lay in y: at +-3 cm one fixed swing misses the 2 cm
    circle on about half the resets, and the swing has to be aimed from the observed block (it was +-1.5 cm, where
    open-loop replay of one demonstration succeeded 80%). x (+-12 mm) is not widened: however far out the block
    lies, the fingers' lip slides it down to the knuckles before it tips, and it lands with its near edge against
    them (measured 5-9 cm out: the same landing within 1 mm), so a wider x range would not need the state."""
    yaw_noise_deg: float = 20.0
    """Reset: the block's yaw is uniform within +-this (degrees): a block put on the hand by a person."""
    mass_range: tuple[float, float] = (0.025, 0.06)
    """Reset: the block's mass (kg) is uniform in this range (``block_mass`` is the scene's nominal value): light
    wood to dense plastic."""
    friction_range: tuple[float, float] = (0.5, 1.0)
    """Reset: the block's sliding friction is uniform in this range (``friction`` is the nominal value): the range
    of wood and plastic on rubber-tipped fingers."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if len(self.block_size) != 3 or min(self.block_size) <= 0:
            raise ConfigError(f"task option 'block_size' must be 3 positive lengths (m), got {self.block_size}")
        if not 90.0 < self.flip_angle_deg <= 180.0:
            raise ConfigError(f"task option 'flip_angle_deg' must be in (90, 180], got {self.flip_angle_deg}")
        if self.success_radius <= 0 or self.block_mass <= 0:
            raise ConfigError("task options 'success_radius' (m) and 'block_mass' (kg) must be > 0")
        check_range("mass_range", self.mass_range)
        check_range("friction_range", self.friction_range)
        if min(self.position_noise) < 0 or self.yaw_noise_deg < 0:
            raise ConfigError("task options 'position_noise' (m) and 'yaw_noise_deg' must be >= 0")


@TASKS.register("flip")
class FlipTask(Task):
    """A block on the fingers, to be flipped over onto the palm centre."""

    name = "flip"
    config_type = FlipConfig
    object_body = "block"
    config: FlipConfig

    @property
    def success_rule(self) -> str:
        c = self.config
        return (
            f"the block's up axis has turned >= {c.flip_angle_deg:g} degrees from the palm normal and its centre "
            f"rests (< {c.rest_speed:g} m/s) within {c.success_radius * 100:g} cm of the palm centre "
            f"(in the palm plane){self.held()}, within {c.time_limit:g} s"
        )

    def reset_ranges(self) -> dict[str, str]:
        c = self.config
        return {
            "block x (m)": f"{c.start_x:g} +- {c.position_noise[0]:g}",
            "block y (m)": f"0 +- {c.position_noise[1]:g}",
            "block yaw (deg)": f"0 +- {c.yaw_noise_deg:g}",
            "block mass (kg)": f"{c.mass_range[0]:g} .. {c.mass_range[1]:g}",
            "block friction": f"{c.friction_range[0]:g} .. {c.friction_range[1]:g}",
        }

    def default_posture(self, desc: HandDescription) -> np.ndarray:
        # Fingers flat up to the distal joints, which curl up: a flat tray with a lip in front.
        q = np.asarray(desc.home, dtype=float).copy()
        start = 0
        for finger in desc.fingers[:-1]:  # the thumb keeps its home pose, out of the way
            n = min(len(finger.joints), 4)
            q[start : start + n] = [0.0, 0.0, 0.0, 0.5][:n]
            start += len(finger.joints)
        return q

    def add_objects(self, spec: mujoco.MjSpec, desc: HandDescription) -> None:
        c = self.config
        half = [s / 2 for s in c.block_size]
        body = spec.worldbody.add_body(name="block", pos=[c.start_x, 0.0, 0.05])
        body.add_freejoint(name="block_free")
        body.add_geom(
            name="block",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=half,
            mass=c.block_mass,
            friction=[c.friction, 0.005, 1e-4],
            condim=4,
            rgba=[0.3, 0.6, 0.9, 1],
        )
        # The up face is marked, so a flipped block is visible in renders.
        body.add_geom(
            name="block_top",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[half[0] * 0.8, half[1] * 0.9, 5e-4],
            pos=[0, 0, half[2]],
            contype=0,
            conaffinity=0,
            density=0,
            rgba=[0.95, 0.95, 0.95, 1],
        )

    def randomize(self, data: mujoco.MjData, rng: np.random.Generator) -> None:
        c = self.config
        model = self._bound()[0]
        x, y = (rng.uniform(-n, n) for n in c.position_noise)
        yaw = math.radians(rng.uniform(-c.yaw_noise_deg, c.yaw_noise_deg))
        self.set_object_mass(rng.uniform(*c.mass_range))
        model.geom_friction[self.block_geom, 0] = rng.uniform(*c.friction_range)
        qpos = free_joint_qpos(self.model, "block_free")
        data.qpos[qpos] = [c.start_x + x, y, 0.05, *yaw_quat(yaw)]
        lower_onto_hand(self.model, data, self.body_id, qpos)

    def bind(self, model: mujoco.MjModel, desc: HandDescription) -> None:
        super().bind(model, desc)
        self.block_geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "block")

    def progress(self, data: mujoco.MjData) -> float:
        m = data.xmat[self.body_id]  # row-major: the body z axis is the third column
        return math.atan2(math.hypot(m[2], m[5]), m[8])  # better conditioned than acos near 0 and pi

    def target_angle(self) -> float:
        return math.pi

    def target_position(self, data: mujoco.MjData) -> np.ndarray:
        return self.palm_centre(data) + [0.0, 0.0, self.config.block_size[2] / 2]

    def in_plane_distance(self, state: ObjectState) -> float:
        """Distance (m) from the block's centre to the palm centre, in the palm plane."""
        return float(np.linalg.norm(state.position[:2] - np.asarray(self.config.palm_centre[:2])))

    def is_success(self, state: ObjectState) -> bool:
        c = self.config
        flipped = state.angle >= math.radians(c.flip_angle_deg)
        resting = float(np.linalg.norm(state.velocity)) < c.rest_speed
        return flipped and resting and self.in_plane_distance(state) <= c.success_radius

    def is_dropped(self, state: ObjectState) -> bool:
        return self._dropped_off_hand(state)
