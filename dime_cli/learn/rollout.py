"""A task scene stepped at a policy's rate, for the scripted operator, the Gymnasium environments and ``dime eval``.

:class:`TaskSim` is the stepping core (:class:`~dime_cli.loop.core.HandLoop`) with what a learner sees added: the
15-d state and the robot image of an :class:`~dime_cli.learn.policy.Observation`. Its :meth:`TaskSim.step` is one
policy action (``HandLoop.act``): fingertip targets (4, 3, wrist frame, m) streamed to the IK at 30 Hz over one
action period, the task judged every control period, success or a drop ending the action early.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dime_cli.errors import ConfigError
from dime_cli.learn.policy import Observation
from dime_cli.loop.core import HandLoop, LoopConfig
from dime_cli.rates import CONTROL_HZ, SETTLE_S, TARGET_HZ, TRANSITION_HZ
from dime_cli.render import ROBOT_IMAGE_QUALITY, check_quality
from dime_cli.tasks import Task, TaskStatus, make_task
from dime_cli.tasks.tracker import ObjectTracker, TrackerConfig

__all__ = ["SETTLE_S", "SimConfig", "TaskSim"]


@dataclass
class SimConfig:
    """How a task is simulated for learning and evaluation."""

    action_hz: float = TRANSITION_HZ
    """Rate at which the policy acts (the paper records at 5 Hz; teleoperation streams at 30 Hz)."""
    hand: str = "allegro_right"
    """Hand description name or file."""
    image_size: int = 0
    """Side of the square robot image rendered with each observation (pixels); 0: no images."""
    stream_hz: float = TARGET_HZ
    """Rate at which targets reach the IK, as in teleoperation: between two actions the targets move linearly from
    the previous action to the new one at this rate (0: hold each action for the whole period)."""
    ramp: float = 1.0
    """Fraction of the action period over which the streamed targets reach the new action (1: linearly over the
    whole period; smaller: sooner, then held)."""
    camera: str = "side"
    """Scene camera for robot images (``dime record`` renders its robot images from ``side``)."""
    image_quality: str = ROBOT_IMAGE_QUALITY
    """Render look of the robot images (:data:`~dime_cli.render.RENDER_QUALITIES`): an image policy observes the
    look it was trained on (``Policy.image_quality``)."""
    privileged: bool = False
    """Observe the object's exact position (an ablation); False: through the :class:`ObjectTracker`, as a real
    set-up would (noise, dropouts, latency)."""
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    """The tracker model used unless ``privileged``."""

    def __post_init__(self) -> None:
        if not 0 < self.action_hz <= CONTROL_HZ:
            raise ConfigError(f"action_hz: expected a rate in (0, {CONTROL_HZ:g}] Hz, got {self.action_hz}")
        if self.image_size < 0:
            raise ConfigError(f"image_size: expected >= 0 pixels, got {self.image_size}")
        check_quality(self.image_quality, "image_quality")

    def loop_config(self, task: str, options: dict[str, Any]) -> LoopConfig:
        """The stepping core's config for ``task`` on the simulated hand."""
        return LoopConfig(
            hand=self.hand,
            task=task,
            task_options=dict(options),
            action_hz=self.action_hz,
            stream_hz=self.stream_hz,
            ramp=self.ramp,
            camera=self.camera,
        )


class TaskSim(HandLoop):
    """One task scene on the simulated hand, stepped one policy action at a time."""

    def __init__(self, task: str, options: dict[str, Any] | None = None, config: SimConfig | None = None) -> None:
        self.sim_config = config or SimConfig()
        self.task_name = task
        self.options = dict(options or {})
        super().__init__(self.sim_config.loop_config(task, self.options))
        self.tracker = ObjectTracker(self.sim_config.tracker)
        """What a camera-based tracker reports of the object (fed the exact position every control period)."""
        self.state_hooks.append(lambda _: self.tracker.record(self.time, self.object_position()))
        self._judges: dict[str, Task] = {}

    @property
    def status(self) -> TaskStatus | None:
        """The task's status after the last reset or action."""
        return self.last_status

    def reset(self, seed: int | None = None) -> Observation:  # type: ignore[override]
        """Seeded reset of the scene, the hand holding the task's posture while the object settles."""
        super().reset(seed)
        self.tracker.reset(seed, self.time, self.object_position())
        return self.observe()

    def state(self) -> np.ndarray:
        """The 15-d state: measured fingertips (4 x 3) then the object's position (wrist frame, m): exact with
        ``privileged``, else the tracker's report (each call is one report: call it once per observation)."""
        seen = self.object_position() if self.sim_config.privileged else self.tracker.report(self.time)
        return np.concatenate([self.fingertips().reshape(12), seen])

    def robot_image(self, size: int) -> np.ndarray:
        """A square robot image (size, size, 3) from the config's camera in the config's look (``image_quality``)."""
        return self.render(size, quality=self.sim_config.image_quality)

    def observe(self) -> Observation:
        """The observation a policy gets now (with a robot image when ``image_size`` > 0)."""
        size = self.sim_config.image_size
        assert self.task is not None
        return Observation(
            self.state(),
            self.task_name,
            self.robot_image(size) if size else None,
            self.backend.read().q.copy(),  # the scene's hand: the loop runs on the simulated backend
            self.data.xquat[self.task.body_id].copy(),
            None if self.controller.q_goal is None else self.controller.q_goal.copy(),
        )

    def judge(self, options: dict[str, Any]) -> Task:
        """This scene's task with other ``options`` (another goal), bound to this scene, to be judged on its
        rollouts; a task that :meth:`Task.implied_by` refuses is a ConfigError naming both."""
        key = repr(sorted(options.items()))
        if key not in self._judges:
            assert self.task is not None
            other = make_task(self.task_name, **options)
            if not other.implied_by(self.task):
                raise ConfigError(
                    f"{self.task_name} with {options} cannot be judged on the rollouts of {self.task_name} with "
                    f"{self.options}: only a goal the main one implies, with the same scene, can"
                )
            other.bind(self.model, self.desc)
            self._judges[key] = other
        return self._judges[key]

    def step(self, targets: np.ndarray | None = None, stop_on_done: bool = True) -> TaskStatus:  # type: ignore[override]
        """One policy action (see ``HandLoop.act``); without targets, one control period."""
        if targets is None:
            super().step()
            status = self.task_status()
            assert status is not None
            self.last_status = status
            return status
        return self.act(targets, stop_on_done)
