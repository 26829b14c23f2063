"""Rotate: a cube on the palm, turned in the plane of the palm (about the wrist z axis) by a target angle.

The paper's rule: success at 90 degrees of in-plane rotation within a minute (it also reports 180 degrees, the
``target_angle_deg`` option). The rotation is accumulated, not read off the current yaw: every evaluation adds the
z component of the cube's rotation since the previous one, so turns beyond 180 degrees count and a cube that
tilts on an edge does not corrupt the count.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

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
    check_rotation_goal,
    free_joint_qpos,
    lower_onto_hand,
    quat_rotation_vector,
    yaw_quat,
)


@dataclass
class RotateConfig(TaskConfig):
    """Settings of the rotate task (plus the shared :class:`TaskConfig` fields)."""

    time_limit: float = 60.0
    """Seconds (simulated) from the reset within which success counts: the paper's minute. The scripted operator
    turns the cube 90 degrees in 7-49 s and 180 degrees in 20-45 s (seeds 9000-9019); a 30 s limit cut off 15% of
    its 90-degree and 55% of its 180-degree turns while the cube was still turning."""
    target_angle_deg: float = 90.0
    """In-plane rotation to reach (degrees); the paper reports 90 and 180."""
    direction: int = 1
    """Which way counts: +1 counter-clockwise about wrist z (seen from above), -1 clockwise, 0 either way. The
    default is the demonstrated way: the paper's task is to turn the cube on in one sense, and every bundled
    demonstration turns it counter-clockwise, so a cube knocked 90 degrees clockwise (as random pushing sometimes
    does) is no success."""
    cube_size: float = 0.045
    """Edge length of the cube (m)."""
    cube_mass: float = 0.05
    """Mass of the cube (kg); 50 g is a 4.5 cm cube of light wood."""
    friction: float = 1.0
    """Sliding friction coefficient of the cube (MuJoCo takes the larger of the two geoms' values)."""
    torsional_friction: float = 0.005
    """Torsional friction (m) of the cube's contacts (condim 4), so a pushed cube does not spin on freely."""
    position_noise: float = 0.012
    """Reset: the cube's centre is uniform within +-this of the palm centre in x and y (m): a cube put down by hand,
    off centre by up to a quarter of its width, so the pushes have to be aimed at where it lies."""
    yaw_noise_deg: float = 45.0
    """Reset: the cube's yaw is uniform within +-this (degrees): every look of a cube (its yaw repeats every 90)."""
    mass_range: tuple[float, float] = (0.03, 0.08)
    """Reset: the cube's mass (kg) is uniform in this range (``cube_mass`` is the scene's nominal value)."""
    friction_range: tuple[float, float] = (0.7, 1.2)
    """Reset: the cube's sliding friction is uniform in this range (``friction`` is the nominal value)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_rotation_goal(self.target_angle_deg, self.direction)
        if not 0.01 <= self.cube_size <= 0.1 or self.cube_mass <= 0:
            raise ConfigError("task options 'cube_size' must be in [0.01, 0.1] m and 'cube_mass' > 0 kg")
        check_range("mass_range", self.mass_range)
        check_range("friction_range", self.friction_range)
        if self.position_noise < 0 or self.yaw_noise_deg < 0:
            raise ConfigError("task options 'position_noise' (m) and 'yaw_noise_deg' must be >= 0")


@TASKS.register("rotate")
class RotateTask(Task):
    """A cube on the palm, to be turned about the palm normal."""

    name = "rotate"
    config_type = RotateConfig
    object_body = "cube"
    config: RotateConfig

    @property
    def success_rule(self) -> str:
        c = self.config
        way = {0: "either way", 1: "counter-clockwise", -1: "clockwise"}[c.direction]
        return (
            f"the cube has turned {c.target_angle_deg:g} degrees ({way}) about the palm normal since the reset, "
            f"still on the hand{self.held()}, within {c.time_limit:g} s"
        )

    def reset_ranges(self) -> dict[str, str]:
        c = self.config
        x, y = c.palm_centre[:2]
        return {
            "cube x (m)": f"{x:g} +- {c.position_noise:g}",
            "cube y (m)": f"{y:g} +- {c.position_noise:g}",
            "cube yaw (deg)": f"0 +- {c.yaw_noise_deg:g}",
            "cube mass (kg)": f"{c.mass_range[0]:g} .. {c.mass_range[1]:g}",
            "cube friction": f"{c.friction_range[0]:g} .. {c.friction_range[1]:g}",
        }

    def add_objects(self, spec: mujoco.MjSpec, desc: HandDescription) -> None:
        c = self.config
        half = c.cube_size / 2
        body = spec.worldbody.add_body(name="cube", pos=[*c.palm_centre[:2], c.palm_centre[2] + half])
        body.add_freejoint(name="cube_free")
        body.add_geom(
            name="cube",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[half] * 3,
            mass=c.cube_mass,
            friction=[c.friction, c.torsional_friction, 1e-4],
            condim=4,
            rgba=[0.95, 0.6, 0.15, 1],
        )
        # A stripe on the top face along the cube's x axis, so its yaw can be seen in renders.
        body.add_geom(
            name="cube_marker",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[half * 0.9, half * 0.15, 0.0005],
            pos=[0, 0, half],
            contype=0,
            conaffinity=0,
            density=0,
            rgba=[0.15, 0.15, 0.6, 1],
        )

    def randomize(self, data: mujoco.MjData, rng: np.random.Generator) -> None:
        c = self.config
        x, y = rng.uniform(-c.position_noise, c.position_noise, size=2)
        yaw = math.radians(rng.uniform(-c.yaw_noise_deg, c.yaw_noise_deg))
        self.set_object_mass(rng.uniform(*c.mass_range))
        self._bound()[0].geom_friction[self.cube_geom, 0] = rng.uniform(*c.friction_range)
        qpos = free_joint_qpos(self.model, "cube_free")
        data.qpos[qpos] = [c.palm_centre[0] + x, c.palm_centre[1] + y, 0.1, *yaw_quat(yaw)]
        lower_onto_hand(self.model, data, self.body_id, qpos)

    def bind(self, model: mujoco.MjModel, desc: HandDescription) -> None:
        super().bind(model, desc)
        self.cube_geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "cube")

    def reset_trackers(self, data: mujoco.MjData) -> None:
        super().reset_trackers(data)
        self._last_quat = data.xquat[self.body_id].copy()
        self._turned = 0.0

    def progress(self, data: mujoco.MjData) -> float:
        quat = data.xquat[self.body_id]
        if getattr(self, "_last_quat", None) is None:  # evaluated before any reset: count from here
            self._last_quat, self._turned = quat.copy(), 0.0
        self._turned += float(quat_rotation_vector(self._last_quat, quat)[2])
        self._last_quat = quat.copy()
        return abs(self._turned) if self.config.direction == 0 else self.config.direction * self._turned

    def target_angle(self) -> float:
        return math.radians(self.config.target_angle_deg)

    def target_position(self, data: mujoco.MjData) -> np.ndarray:
        return self.palm_centre(data) + [0.0, 0.0, self.config.cube_size / 2]

    def is_success(self, state: ObjectState) -> bool:
        return state.angle >= self.target_angle()

    def is_dropped(self, state: ObjectState) -> bool:
        return self._dropped_off_hand(state)

    def implied_by(self, main: Task) -> bool:
        """A smaller turn the same way, all else equal: a cube turned 180 degrees and held has turned 90 degrees and
        held (the accumulated angle is continuous), so Rotate 90 is judged on Rotate 180's rollouts."""
        if not isinstance(main, RotateTask):
            return False
        smaller = replace(self.config, target_angle_deg=main.config.target_angle_deg)
        return smaller == main.config and self.config.target_angle_deg <= main.config.target_angle_deg
