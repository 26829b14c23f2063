"""Gymnasium environments over the dime tasks, for evaluation and reinforcement learning.

``dime/Flip-v0``, ``dime/Spin-v0``, ``dime/Rotate-v0`` (90 degrees) and ``dime/Rotate180-v0``: the action is the
12-d fingertip targets (index, middle, ring, thumb; wrist frame, m), applied through the same IK and 300 Hz PD +
gravity-compensation controller as teleoperation, at ``action_hz`` (5 Hz as recorded, or 30 Hz as streamed); the
observation is the paper's 15-d state (float32), or a dict with the robot image as well when ``image_size`` > 0
(rendered in ``image_quality``'s look). The reward is the task's dense reward (named terms in ``info['terms']``);
an episode terminates on success or a drop and is truncated at the task's time limit.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dime_cli.learn.extra import require
from dime_cli.learn.rollout import SimConfig, TaskSim
from dime_cli.render import ROBOT_IMAGE_QUALITY

gym = require("gymnasium")
spaces = gym.spaces

ACTION_LOW = np.array([-0.10, -0.12, -0.05] * 4, dtype=np.float32)
ACTION_HIGH = np.array([0.16, 0.12, 0.16] * 4, dtype=np.float32)
"""Bounds of the fingertip targets (m, wrist frame): a box around the whole hand's workspace."""


def targets_from_action(action: np.ndarray) -> np.ndarray:
    """Fingertip targets (12,) in metres from a normalized action in [-1, 1] (linear onto the workspace box)."""
    a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
    return ACTION_LOW + (a + 1.0) * 0.5 * (ACTION_HIGH - ACTION_LOW)


def action_from_targets(targets: np.ndarray) -> np.ndarray:
    """The normalized action (12,) that :func:`targets_from_action` maps to ``targets`` (m)."""
    t = np.asarray(targets, dtype=np.float64).reshape(12)
    return np.clip(2.0 * (t - ACTION_LOW) / (ACTION_HIGH - ACTION_LOW) - 1.0, -1.0, 1.0).astype(np.float32)


ENV_IDS = {
    "dime/Flip-v0": ("flip", {}),
    "dime/Spin-v0": ("spin", {}),
    "dime/Rotate-v0": ("rotate", {}),
    "dime/Rotate180-v0": ("rotate", {"target_angle_deg": 180.0}),
}
"""Registered ids -> (task, task options)."""


class DimeTaskEnv(gym.Env):
    """One dime task as a Gymnasium environment."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 5}

    def __init__(
        self,
        task: str = "rotate",
        task_options: dict[str, Any] | None = None,
        action_hz: float = 5.0,
        image_size: int = 0,
        image_quality: str = ROBOT_IMAGE_QUALITY,
        render_mode: str | None = None,
        render_size: int = 240,
        normalized_actions: bool = True,
    ) -> None:
        self.sim = TaskSim(
            task, task_options, SimConfig(action_hz=action_hz, image_size=image_size, image_quality=image_quality)
        )
        self.render_mode, self.render_size = render_mode, render_size
        self.normalized_actions = normalized_actions
        self.metadata = {**self.metadata, "render_fps": int(round(action_hz))}
        self.action_space = (
            spaces.Box(-1.0, 1.0, shape=(12,), dtype=np.float32)
            if normalized_actions
            else spaces.Box(ACTION_LOW, ACTION_HIGH, dtype=np.float32)
        )
        state = spaces.Box(-1.0, 1.0, shape=(15,), dtype=np.float32)
        if image_size:
            image = spaces.Box(0, 255, shape=(image_size, image_size, 3), dtype=np.uint8)
            self.observation_space = spaces.Dict({"state": state, "image": image})
        else:
            self.observation_space = state

    def _obs(self, observation: Any) -> Any:
        state = np.clip(observation.state, -1.0, 1.0).astype(np.float32)
        if isinstance(self.observation_space, spaces.Dict):
            return {"state": state, "image": observation.image}
        return state

    def _info(self) -> dict[str, Any]:
        s = self.sim.status
        assert s is not None
        return {
            "terms": dict(s.rewards),
            "success": s.success,
            "dropped": s.dropped,
            "time": s.time,
            "angle": s.state.angle,
            "task": self.sim.task_name,
        }

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        """Seeded reset; without a seed the episode seed comes from the environment's generator."""
        super().reset(seed=seed)
        episode_seed = int(self.np_random.integers(2**31 - 1))
        return self._obs(self.sim.reset(episode_seed)), self._info()

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict]:
        """Apply fingertip targets (12,) for one action period."""
        a = np.asarray(action, dtype=np.float64)
        targets = targets_from_action(a) if self.normalized_actions else np.clip(a, ACTION_LOW, ACTION_HIGH)
        status = self.sim.step(targets.reshape(4, 3))
        obs = self._obs(self.sim.observe())
        terminated = bool(status.success or status.dropped)
        truncated = bool(status.timed_out and not terminated)
        return obs, float(status.rewards["total"]), terminated, truncated, self._info()

    def render(self) -> np.ndarray | None:
        """An RGB frame from the ``side`` camera (render_mode ``rgb_array``)."""
        if self.render_mode != "rgb_array":
            return None
        return self.sim.render(self.render_size, camera="side")

    def close(self) -> None:
        """Free the renderer."""
        self.sim.close()


def register_envs() -> list[str]:
    """Register the dime environments with Gymnasium (idempotent); returns their ids."""
    for env_id, (task, options) in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(env_id, entry_point=DimeTaskEnv, kwargs={"task": task, "task_options": options})
    return list(ENV_IDS)


register_envs()
