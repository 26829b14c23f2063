"""The one stepping core: the hand (alone or in a task scene), its controller and a backend, stepped at 300 Hz.

Everything that moves the hand runs through :class:`HandLoop`: ``dime sim``, learner rollouts and evaluation, the
Gymnasium environments, the scripted operator's recordings, replay (MuJoCo and CAN), teleoperation (lockstep, and
real time through a control process), the control process's child, the benchmarks and ``dime can hold``.

The rules it keeps, once:

- **reset(seed)**: the scene is reset (seeded), the controller holds the task's posture (the hand's home pose
  without a task) for ``settle_s`` of backend time so the object comes to rest, then the task's trackers restart:
  the episode's time 0 (:attr:`HandLoop.origin`) is the end of the settling. A replay settles for as long as the
  recording did (its ``clock_origin_s``), so one seed gives one trajectory everywhere.
- **step()**: one control period (read, torques, apply, physics or the bus), then the state hooks (recorders).
- **act(targets)**: one policy action at ``action_hz``; between two actions the fingertip targets stream linearly
  to the IK at ``stream_hz`` (30 Hz, as in teleoperation), the task judged every period.

Only this module constructs a :class:`~dime_cli.control.controller.HandController` or a
:class:`~dime_cli.control.mujoco_backend.MujocoBackend`; :func:`open_backend` turns a
:class:`~dime_cli.control.backend.BackendConfig` into the registered backend it names.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from dime_cli.control.backend import BACKENDS, BackendConfig, HandBackend, JointState
from dime_cli.control.controller import ControllerConfig, HandController
from dime_cli.control.mujoco_backend import MujocoBackend
from dime_cli.errors import ConfigError, DimeError
from dime_cli.hand.description import HandDescription, load_hand
from dime_cli.hand.model import compile_spec, scene_spec
from dime_cli.rates import CONTROL_HZ, SETTLE_S, TARGET_HZ, TRANSITION_HZ, steps_per

if TYPE_CHECKING:
    from dime_cli.render import Renderer
    from dime_cli.tasks.base import Task, TaskStatus

StateHook = Callable[[JointState], None]
"""Called after every control step with the joint state (at 300 Hz): recorders log them."""


@dataclass(frozen=True)
class LoopConfig:
    """What a :class:`HandLoop` builds and how it steps (picklable: the control process's child is built from it)."""

    hand: str = "allegro_right"
    """Bundled hand name or a hand TOML file."""
    task: str | None = None
    """Registered task whose scene the hand stands in (flip, spin, rotate), or None for the hand alone."""
    task_options: dict[str, Any] = field(default_factory=dict)
    """The task's config options (``make_task(task, **task_options)``)."""
    backend: BackendConfig = field(default_factory=BackendConfig)
    """The hand backend: mujoco (the scene itself) or can (the Allegro hand, or its emulator)."""
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    """Settings of the torque controller and its IK."""
    settle_s: float = SETTLE_S
    """Seconds the hand holds its posture after a reset before the episode starts (the object comes to rest)."""
    action_hz: float = TRANSITION_HZ
    """Rate of :meth:`HandLoop.act`'s actions (Hz)."""
    stream_hz: float = TARGET_HZ
    """Rate at which targets reach the IK between two actions (Hz); 0: each action held for its whole period."""
    ramp: float = 1.0
    """Fraction of the action period over which streamed targets reach the new action (1: over the whole period)."""
    camera: str = "side"
    """Scene camera :meth:`HandLoop.render` uses by default."""
    control_process: bool = False
    """Run the 300 Hz loop in a control process of its own (real time, ``dime_cli.loop.process``); this process
    then solves the IK, hands joint goals over and mirrors the hand into its scene."""
    spin: float = 3e-4
    """Control process, simulated hand: the last part of each period (s) is waited by spinning, for precision."""
    start_timeout: float = 60.0
    """Control process: seconds to wait for the child to build its backend (the CAN handshake included)."""

    def __post_init__(self) -> None:
        if not 0 < self.action_hz <= CONTROL_HZ:
            raise ConfigError(f"action_hz: expected a rate in (0, {CONTROL_HZ:g}] Hz, got {self.action_hz}")
        if not 0 <= self.stream_hz <= CONTROL_HZ:
            raise ConfigError(f"stream_hz: expected a rate in [0, {CONTROL_HZ:g}] Hz, got {self.stream_hz}")
        if not 0 < self.ramp <= 1:
            raise ConfigError(f"ramp: expected a fraction in (0, 1], got {self.ramp}")
        if not 0 <= self.settle_s < 60:
            raise ConfigError(f"settle_s: expected 0 to 60 s, got {self.settle_s}")


def open_backend(config: BackendConfig, desc: HandDescription, scene: HandBackend) -> HandBackend:
    """The started backend ``config`` names (a registered backend); ``scene`` is the loop's simulated hand."""
    return BACKENDS.get(config.name).open(config, desc, scene)


def build_scene(desc: HandDescription, task: Task | None) -> mujoco.MjModel:
    """The scene of a task (built for this hand), or the hand alone on a floor."""
    return task.build(desc) if task is not None else compile_spec(scene_spec(desc))


class HandLoop:
    """The hand in its scene, its controller and a backend, with one reset rule and one stepping rule."""

    def __init__(
        self,
        config: LoopConfig | None = None,
        *,
        task: Task | None = None,
        desc: HandDescription | None = None,
        backend: HandBackend | None = None,
    ) -> None:
        """``task``/``desc`` override the config's names (a task built by the caller); ``backend`` is used instead
        of opening one (a benchmark that opens its own bus)."""
        self.config = c = config or LoopConfig()
        self.desc = desc if desc is not None else load_hand(c.hand)
        if task is None and c.task:
            from dime_cli.tasks import make_task

            task = make_task(c.task, **c.task_options)
        self.task = task
        self.model = build_scene(self.desc, task)
        self.data = mujoco.MjData(self.model)
        self.scene = MujocoBackend(self.desc, self.model, self.data)
        """The simulated hand of the scene: the backend itself on MuJoCo, the mirror of any other hand."""
        self.controller = HandController(self.desc, c.controller)
        self.lock = threading.Lock()
        """Held while the scene changes (a viewer in another thread draws it)."""
        self.state_hooks: list[StateHook] = []
        """Called after every control step with its joint state (recorders)."""
        self.steps = 0
        """Control steps since the last reset."""
        self.origin = 0.0
        """Backend time of the episode's start: the end of the last reset's settling."""
        self.last_status: TaskStatus | None = None
        """The task's status after the last reset, step or action."""
        self._last_targets: np.ndarray | None = None
        self._renderers: dict[tuple[int, int, str, str], Renderer] = {}
        if backend is None:
            backend = self._open(c)
        self.backend = backend
        backend.on_target_timeout = self._hold_where_it_is
        self.controller.set_joint_targets(backend.read().q)

    def _open(self, c: LoopConfig) -> HandBackend:
        if c.control_process:
            from dime_cli.loop.process import ControlProcess

            return ControlProcess(c, self.desc, self.model.nq, self.model.nv).start()
        return open_backend(c.backend, self.desc, self.scene)

    def _hold_where_it_is(self, state: JointState) -> None:
        self.controller.set_joint_targets(state.q)

    # ---- the reset rule ----
    @property
    def posture(self) -> np.ndarray:
        """The joint angles the hand holds after a reset: the task's posture, or the hand's home pose."""
        return self.task.posture() if self.task is not None else np.asarray(self.desc.home, dtype=float)

    def reset(self, seed: int | None = None) -> TaskStatus | None:
        """Seeded reset of the scene; the hand holds its posture for ``settle_s``, then the episode starts."""
        q0 = self.posture
        with self.lock:
            if self.task is not None:
                self.task.reset(self.data, seed)
            else:  # the hand alone starts over too: time 0, at rest at its posture
                mujoco.mj_resetData(self.model, self.data)
                self.scene.set_joint_positions(q0)
            self.controller.reset()
            self.controller.set_joint_targets(q0)
        self._last_targets = None
        origin = self.backend.reset(seed)  # a control process resets and settles its own scene by this same rule
        if origin is not None:  # its steps since then are the episode's: advance() hands them to the hooks
            self.sync()
        else:
            for _ in range(round(self.config.settle_s * CONTROL_HZ)):
                self.controller.step(self.backend)
            origin = self.stamp()
        with self.lock:
            if self.task is not None:
                self.task.reset_trackers(self.data)
        self.steps = 0
        self.origin = origin
        self.last_status = self.task_status()
        return self.last_status

    # ---- targets ----
    def set_fingertip_targets(self, tips: np.ndarray) -> np.ndarray:
        """Fingertip targets (n_fingers x 3, wrist frame, m) -> IK -> the joint goal; returns it."""
        q = self.controller.set_fingertip_targets(tips, self.backend.read().q)
        self.backend.set_goal(q)
        return q

    def set_joint_targets(self, q: np.ndarray) -> np.ndarray:
        """Set the joint goal directly (rad), kept inside the soft limits; returns it."""
        goal = self.controller.set_joint_targets(q)
        self.backend.set_goal(goal)
        return goal

    # ---- stepping ----
    def step(self) -> JointState:
        """One control period, then the state hooks; returns the joint state the torques were computed from."""
        return self._step()

    def _step(self) -> JointState:
        if self.backend.runs_controller:  # its own loop steps; wait for its next period
            self.backend.wait()
            state = self.backend.read()
        else:
            state = self.controller.step(self.backend)
        self.steps += 1
        for hook in self.state_hooks:
            hook(state)
        return state

    def advance(self, seconds: float) -> JointState:
        """Step through the control periods of ``seconds`` (lockstep), or, when the backend runs its own loop in
        real time, catch up with what it did (its steps to the hooks, its scene mirrored)."""
        if self.backend.runs_controller:
            self.backend.check()
            states = self.backend.drain()
            self.steps += len(states)
            for state in states:
                for hook in self.state_hooks:
                    hook(state)
            self.sync()
            return states[-1] if states else self.backend.read()
        state = self.backend.read()
        for _ in range(max(1, round(seconds / self.backend.period))):
            state = self._step()
        self.sync()
        return state

    def act(self, targets: np.ndarray, stop_on_done: bool = True) -> TaskStatus:
        """One policy action: fingertip targets (4, 3) streamed at ``stream_hz`` over one period of ``action_hz``,
        the task judged every control period; with ``stop_on_done`` the action ends early at success or a drop."""
        if self.task is None:
            raise DimeError("act() judges a task: the loop has no task scene")
        c = self.config
        targets = np.asarray(targets, dtype=np.float64).reshape(len(self.desc.fingers), 3)
        start = self._last_targets if self._last_targets is not None else targets
        self._last_targets = targets
        n = steps_per(c.action_hz)
        every = steps_per(c.stream_hz) if c.stream_hz > 0 else n
        status = self.last_status
        for i in range(n):
            if i % every == 0:
                g = min(1.0, (i + every) / max(1.0, n * c.ramp))
                self.set_fingertip_targets(start + (targets - start) * g)
            self._step()
            status = self.task.status(self.data)
            if status.done and stop_on_done:
                break
        assert status is not None
        self.last_status = status
        return status

    # ---- what the scene shows ----
    def sync(self) -> None:
        """Bring the loop's scene up to the backend: a control process's simulation state is copied in, a hand
        that does not see the scene (the real one) is mirrored kinematically from its measured joints."""
        if self.backend is self.scene:
            return
        with self.lock:
            if self.backend.observes_scene:
                self.backend.mirror(self.data, self.model)
            else:
                self.scene.set_joint_positions(self.backend.read().q)

    def stamp(self) -> float:
        """Backend time of the scene's state (the mirrored simulation time, or the hand's clock)."""
        return float(self.data.time) if self.backend.observes_scene else self.backend.read().stamp

    @property
    def time(self) -> float:
        """Seconds since the episode started (the end of the last reset's settling)."""
        return self.stamp() - self.origin

    def task_status(self) -> TaskStatus | None:
        """The task's status now; None without a task, or when the backend does not see the object."""
        if self.task is None or not self.backend.observes_scene:
            return None
        with self.lock:
            return self.task.status(self.data)

    def fingertips(self) -> np.ndarray:
        """Measured fingertip positions (n_fingers x 3, wrist frame, m) of the scene's hand."""
        with self.lock:
            return self.scene.fingertips()

    def object_position(self) -> np.ndarray:
        """The task's object point (wrist frame, m): what the learners observe."""
        if self.task is None:
            raise DimeError("the loop has no task scene: there is no object")
        return self.task.object_position(self.data)

    def render(
        self, width: int, height: int | None = None, camera: str | None = None, quality: str = "full"
    ) -> np.ndarray:
        """An RGB image (height, width, 3) of the scene from a scene camera (default: the config's) with a
        render ``quality`` (:data:`~dime_cli.render.RENDER_QUALITIES`)."""
        from dime_cli.render import Renderer

        key = (width, height or width, camera or self.config.camera, quality)
        if key not in self._renderers:
            self._renderers[key] = Renderer(self.model, key[0], key[1], camera=key[2], quality=quality)
        with self.lock:
            return self._renderers[key].render(self.data).copy()

    def finite(self) -> bool:
        """The physics state is finite (no NaN or inf)."""
        return bool(np.isfinite(self.data.qpos).all() and np.isfinite(self.data.qvel).all())

    def close(self) -> None:
        """Torques off (always), free the renderers. Idempotent."""
        try:
            self.backend.stop("loop closed")
        finally:
            for r in self._renderers.values():
                r.close()
            self._renderers.clear()

    def __enter__(self) -> HandLoop:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
