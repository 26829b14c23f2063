"""The learners' environment: one dime task, 16 joint targets at ``action_hz``, a fixed horizon.

The action is the hand's 16 joint targets relative to the task's held posture, normalized per joint and piecewise
linear: a = 0 is the posture, a = 1 the upper soft limit, a = -1 the lower one. A zero action holds the start posture
(the hold baseline) and [-1, 1] reaches every joint angle. The 300 Hz PD + gravity-compensation controller of
teleoperation tracks the goal; no fingertip IK runs (docs/rl.md measures why). The observation (35,) is the paper's
15-d state (fingertips, object position; x10, so decimetres) plus the 16 measured joint angles (rad) and the object's
quaternion; with ``turn`` also the object's turn since the episode's first observation (39,: the quaternion q q0^-1,
see :func:`turn`). With ``action="change"`` the action changes the joint goal instead of setting it (the goal moves
by ``change_scale`` x a of each joint's normalized range per step, kept in [-1, 1]; a zero action holds the goal),
and the observation also holds the goal itself (16 more, rad): a held output keeps raising the push on a peg that
sticks, as an integral term does against dry friction (docs/rl.md, Spin). Episodes have a fixed length
(``horizon_s``): success or a drop does not end them, so every rollout of a fixed number of steps ends on an episode
boundary (what makes ``--resume`` exact). An episode succeeds if the task's success rule held at any control period;
the reward at each step is the task's dense reward at its end (named terms in ``info['terms']``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from dime_cli.errors import ConfigError, DimeError
from dime_cli.learn.extra import require
from dime_cli.learn.policy import Observation
from dime_cli.learn.rollout import SimConfig, TaskSim
from dime_cli.learn.runner import ActionSpace, RolloutJob
from dime_cli.rates import steps_per
from dime_cli.tasks import TaskStatus

gym = require("gymnasium")

OBS_DIM = 35
"""Fingertips (12) and object position (3), both x10; joint angles (16, rad); object quaternion (4, w x y z)."""
TURN_DIM = 4
"""With ``RLEnvConfig.turn``: the object's turn since the episode's first observation (the quaternion q q0^-1, world
frame; see :func:`turn`), after the OBS_DIM entries."""
GOAL_DIM = 16
"""With ``RLEnvConfig.action == "change"``: the joint goal the controller holds (rad, command order), last."""
ACTIONS = ("goal", "change")
"""What an action is: the normalized joint goal itself, or a change of it (see the module docstring)."""
ACTION_DIM = 16
"""One normalized joint target per hand joint (command order)."""
POSITION_SCALE = 10.0
"""Positions enter the observation in decimetres, so every entry is of order one."""
HORIZONS = {"flip": 2.5, "spin": 10.0, "rotate": 30.0}
"""Default episode length per task (s): longer than every bundled scripted demonstration (flip 1.3-2.3 s, spin
3.6-7.2 s, rotate 5.7-27.3 s), so a policy as quick as the demonstrator can succeed from every reset. Spin's is
its task's time limit. Measured by replaying each demonstration's joint-target actions from its own reset seed
(docs/rl.md): spin 27/30 succeed within the former 6 s and 30/30 within 10 s; rotate 5/30 within the former 15 s."""


@dataclass
class RLEnvConfig:
    """The task and the action rate of the learners' environment."""

    task: str = "flip"
    """Task name (flip, spin, rotate)."""
    task_options: dict[str, Any] = field(default_factory=dict)
    """Options of the task (its config fields)."""
    action_hz: float = 10.0
    """Rate at which the policy acts (Hz); 300 / action_hz control periods run per step."""
    horizon_s: float | None = None
    """Episode length (s, simulated, after the settle); None: the task's entry in HORIZONS."""
    turn: bool = False
    """Also observe the object's turn since the episode's first observation (see :func:`turn`; docs/rl.md measures
    it: it did not help the BC start or DAPG at 60,000 steps, BCRL on Spin did better with it; off by default)."""
    action: str = "goal"
    """``goal``: an action is the normalized joint goal; ``change``: it changes the goal by ``change_scale`` x a per
    step and the goal is observed too (see the module docstring; docs/rl.md measures both on Spin)."""
    change_scale: float = 0.5
    """With ``action="change"``: the change of the normalized goal (fraction of each joint's half-range) of a full
    action, per step (0.5 at 10 Hz: from the posture to a limit in 0.2 s; the session-15 trial's value)."""

    def __post_init__(self) -> None:
        if self.action not in ACTIONS:
            raise ConfigError(f"action: expected one of {', '.join(ACTIONS)}, got {self.action!r}")
        if not 0 < self.change_scale <= 2.0:
            raise ConfigError(f"change_scale: expected a change in (0, 2] per step, got {self.change_scale}")
        if not 1.0 <= self.action_hz <= 100.0 or 300.0 % self.action_hz > 1e-9:
            raise ConfigError(f"action_hz: expected a divisor of 300 Hz in [1, 100], got {self.action_hz}")
        if self.horizon_s is not None and not self.horizon_s > 0:
            raise ConfigError(f"horizon_s: expected > 0 s, got {self.horizon_s}")

    @property
    def horizon(self) -> float:
        """Episode length (s)."""
        return self.horizon_s if self.horizon_s is not None else HORIZONS.get(self.task, 10.0)

    @property
    def obs_dim(self) -> int:
        """Length of the observation (:func:`observation_width`)."""
        return observation_width(self.turn, self.observes_goal)

    @property
    def observes_goal(self) -> bool:
        """Whether the observation holds the controller's joint goal (``action="change"``)."""
        return self.action == "change"

    @property
    def space(self) -> JointTargets:
        """The action space of one episode."""
        return JointTargets(self.steps, self.change_scale if self.action == "change" else 0.0)

    @property
    def steps(self) -> int:
        """Policy steps per episode."""
        return max(1, round(self.horizon * self.action_hz))

    @property
    def sim(self) -> SimConfig:
        """How the task is simulated: joint goals held for the whole action period (no target streaming)."""
        return SimConfig(action_hz=self.action_hz, stream_hz=0.0)

    def job(self, seed: int, noise_seed: int | None = None) -> RolloutJob:
        """The rollout job of one episode in this environment (``noise_seed``: sampled actions; None: the mean)."""
        return RolloutJob(
            self.task,
            int(seed),
            dict(self.task_options),
            self.sim,
            True,
            self.space,
            None if noise_seed is None else int(noise_seed),
        )


def stored_env(env: dict[str, Any]) -> dict[str, Any]:
    """The environment fields of a run's ``config.json``, with those added since it was written at their defaults
    (which is what the run used)."""
    return {**asdict(RLEnvConfig()), **env}


def observation_width(with_turn: bool, with_goal: bool = False) -> int:
    """Length of the learners' observation: OBS_DIM, TURN_DIM more with the turn, GOAL_DIM more with the goal."""
    return OBS_DIM + (TURN_DIM if with_turn else 0) + (GOAL_DIM if with_goal else 0)


def turn(quaternion: np.ndarray, start: np.ndarray) -> np.ndarray:
    """The rotation q q0^-1 (w x y z, world frame) that takes the object from its orientation ``start`` (q0) to
    ``quaternion`` (q), for one (4,) quaternion or (T, 4) rows.

    Spin succeeds at the turn its reset drew (90-150 degrees) since the reset and Rotate at 90 or 180, both from a
    random start (the knob +-60 degrees, the cube's yaw), so the pose alone does not say how far the object has
    turned; ROBEL's valve tasks observe their goal-relative angle for the same reason. Nothing is wrapped or
    sign-normalized: the simulator's quaternions are continuous in time, so the turn is too (a half turn about z is
    (0, 0, 0, 1), a whole one -1), and measured orientations would give it by the same product."""
    q, q0 = np.asarray(quaternion, dtype=np.float64), np.asarray(start, dtype=np.float64)
    w1, x1, y1, z1 = np.moveaxis(q, -1, 0)
    w2, x2, y2, z2 = q0[..., 0], -q0[..., 1], -q0[..., 2], -q0[..., 3]
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def observation_vector(
    state: np.ndarray,
    joints: np.ndarray,
    quaternion: np.ndarray,
    start: np.ndarray | None = None,
    with_turn: bool = False,
    goal: np.ndarray | None = None,
) -> np.ndarray:
    """The learners' observation (see OBS_DIM), float32, of one step's 15-d state, joint angles and object
    quaternion, or of (T, ...) rows of them; ``start`` is the object's quaternion at the episode's first
    observation (None: that of the first row, or of this one), used ``with_turn`` only; ``goal``: the controller's
    joint goal (rad), observed last where given."""
    q = np.asarray(quaternion, dtype=np.float64)
    parts = [np.asarray(state, dtype=np.float64) * POSITION_SCALE, joints, q]
    if with_turn:
        q0 = (q[0] if q.ndim > 1 else q) if start is None else np.asarray(start, dtype=np.float64)
        parts.append(turn(q, np.broadcast_to(q0, q.shape)))
    if goal is not None:
        parts.append(np.asarray(goal, dtype=np.float64))
    return np.concatenate(parts, axis=-1).astype(np.float32)


def observed(obs: Observation, start: np.ndarray | None, env: RLEnvConfig) -> np.ndarray:
    """The learners' observation in ``env`` of what :class:`TaskSim` shows a policy (``start``: the object's
    quaternion at the episode's first observation; None: this is the first)."""
    if obs.joints is None or obs.object_quaternion is None:
        raise DimeError("an RL policy observes the joint angles and the object quaternion; this observation has none")
    if env.observes_goal and obs.goal is None:
        raise DimeError("an RL policy that changes the joint goal observes it; this observation has none")
    goal = obs.goal if env.observes_goal else None
    return observation_vector(obs.state, obs.joints, obs.object_quaternion, start, env.turn, goal)


def _clipped(action: np.ndarray) -> np.ndarray:
    """A normalized action (ACTION_DIM,), float64, clipped to [-1, 1]."""
    return np.clip(np.asarray(action, dtype=np.float64).reshape(ACTION_DIM), -1.0, 1.0)


def _half_ranges(sim: TaskSim) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The posture and each joint's range above and below it inside the soft limits (rad; at least 1e-6): a = 0,
    a = 1 and a = -1 (the posture is computed once: the task derives it on each call)."""
    posture, lo, hi = sim.posture, sim.controller.lower, sim.controller.upper
    return posture, np.maximum(hi - posture, 1e-6), np.maximum(posture - lo, 1e-6)


def goal_from_action(sim: TaskSim, action: np.ndarray) -> np.ndarray:
    """Joint goal (16, rad) of a normalized action in ``sim`` (see the module docstring)."""
    a, (posture, up, down) = _clipped(action), _half_ranges(sim)
    return np.clip(posture + np.where(a >= 0, a * up, a * down), sim.controller.lower, sim.controller.upper)


def action_from_goal(sim: TaskSim, q: np.ndarray) -> np.ndarray:
    """The normalized action whose goal is ``q`` (rad) in ``sim``, clipped to [-1, 1] (the inverse of
    :func:`goal_from_action` inside the soft limits)."""
    posture, up, down = _half_ranges(sim)
    dq = np.asarray(q, dtype=np.float64) - posture
    return np.clip(np.where(dq >= 0, dq / up, dq / down), -1.0, 1.0)


def changed(goal: np.ndarray, action: np.ndarray, scale: float) -> np.ndarray:
    """The normalized goal after a change action: ``goal + scale * clip(action)``, kept in [-1, 1]."""
    return np.clip(np.asarray(goal, dtype=np.float64) + scale * _clipped(action), -1.0, 1.0)


@dataclass(frozen=True)
class JointTargets(ActionSpace):
    """The learners' action space on the rollout runner: a normalized joint goal (or, with ``change``, a change of
    the goal the controller holds) held for one action period (the task judged every control period), ``steps``
    actions an episode whatever happens."""

    steps: int
    """Policy steps per episode."""
    change: float = 0.0
    """0: an action is the normalized goal; > 0: it changes the goal by ``change`` x a
    (``RLEnvConfig.change_scale``)."""

    def apply(self, sim: TaskSim, action: np.ndarray) -> TaskStatus:
        if self.change:
            held = sim.controller.q_goal
            now = np.zeros(ACTION_DIM) if held is None else action_from_goal(sim, held)
            action = changed(now, action, self.change)
        sim.set_joint_targets(goal_from_action(sim, action))
        succeeded = False
        for _ in range(steps_per(sim.config.action_hz)):
            status = sim.step()  # one control period, the task judged after it
            succeeded = succeeded or status.success
        return replace(status, success=succeeded)

    def ends(self, steps: int, status: TaskStatus) -> bool:
        return steps >= self.steps


def episode_seed(base: int, index: int) -> int:
    """The reset seed of training episode ``index`` of run seed ``base``: never below 10**6, so the evaluation
    seeds 0 .. 10**6-1 (those of ``dime eval``) stay held out."""
    return 10**6 + (int(base) % 1000) * 10**6 + int(index)


class JointTargetEnv(gym.Env):  # type: ignore[name-defined]
    """A dime task with joint-target actions (see the module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, config: RLEnvConfig | None = None, render_mode: str | None = None, **overrides: Any) -> None:
        self.config = config or RLEnvConfig(**overrides)
        c = self.config
        self.sim = TaskSim(c.task, c.task_options, c.sim)
        self.space = c.space
        self.period_steps = steps_per(c.action_hz)
        """Control periods per action."""
        self.render_mode = render_mode
        self.posture = self.sim.posture
        self.lower, self.upper = self.sim.controller.lower, self.sim.controller.upper
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(ACTION_DIM,), dtype=np.float32)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(c.obs_dim,), dtype=np.float32)
        self.base_seed = 0
        self.episode_index = 0
        """Training episodes reset so far; the next reset without a seed uses episode_seed(base_seed, this)."""
        self.sequence_only = False
        """Ignore reset seeds and always draw the training sequence (Stable-Baselines3's vector envs pass seeds of
        their own at the first reset; the run's seeds must not depend on them)."""
        self._t = 0
        self._succeeded = False
        self._terms: dict[str, float] = {}
        self._return = 0.0
        self._start: np.ndarray | None = None
        """The object's quaternion at the episode's first observation (the start of its turn)."""

    # ---- the action map ----
    def goal_from_action(self, action: np.ndarray) -> np.ndarray:
        """Joint goal (16, rad) of a normalized action."""
        return goal_from_action(self.sim, action)

    def action_from_goal(self, q: np.ndarray) -> np.ndarray:
        """The normalized goal of ``q`` (rad; clipped to [-1, 1]): with ``action="goal"``, the action that sets it."""
        return action_from_goal(self.sim, q)

    # ---- gymnasium ----
    def observe(self) -> np.ndarray:
        """The observation now (one tracker report)."""
        return observed(self.sim.observe(), self._start, self.config)

    def seed_training(self, base: int, episode_index: int = 0) -> None:
        """Seed the training-episode sequence (resets without a seed draw episode_seed(base, k), k = 0, 1, ...)."""
        self.base_seed, self.episode_index = int(base), int(episode_index)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """Reset with ``seed`` (an evaluation episode) or the next training seed; the hand settles first. The
        episode is the rollout runner's of the same seed (``RLEnvConfig.job``)."""
        super().reset(seed=seed)
        if seed is None or self.sequence_only:
            seed = episode_seed(self.base_seed, self.episode_index)
            self.episode_index += 1
        first = self.sim.reset(int(seed))
        self._start = np.asarray(first.object_quaternion, dtype=np.float64)
        obs = observed(first, None, self.config)
        self._t, self._succeeded, self._return = 0, False, 0.0
        self._terms = {}
        return obs, {"seed": int(seed)}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Hold the goal of ``action`` for one action period; truncated at the horizon, never terminated."""
        status = self.space.apply(self.sim, action)
        self._succeeded = self._succeeded or status.success
        self._t += 1
        reward = float(status.rewards["total"])
        self._return += reward
        for k, v in status.rewards.items():
            self._terms[k] = self._terms.get(k, 0.0) + float(v)
        truncated = self.space.ends(self._t, status)
        info: dict[str, Any] = {"terms": dict(status.rewards), "success": bool(status.success)}
        if truncated:
            info["episode_summary"] = {
                "return": self._return,
                "success": self._succeeded,
                "terms": dict(self._terms),
                "dropped": bool(status.dropped),
            }
        return self.observe(), reward, False, truncated, info

    def render(self) -> np.ndarray | None:
        """An RGB frame from the ``side`` camera (render_mode ``rgb_array``)."""
        return self.sim.render(240, 240, "side") if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        """Free the renderer."""
        self.sim.close()
