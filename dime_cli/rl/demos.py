"""Recorded episodes as demonstrations in the learners' space: observations and normalized joint targets.

The episodes hold the measured joint angles, fingertips and object pose at 5 Hz (``/hand/joint_states``,
``/hand/fingertips``, ``/object/pose``). Each stream is interpolated linearly onto the environment's action grid
(quaternions renormalized). The action at grid time t is the joint goal the teleoperation controller had
``lead`` periods later: the recorded fingertip targets (``/action/fingertip_targets``, camera rate) solved once
through the same warm-started IK, expressed as the environment's normalized goal (see
:class:`~dime_cli.rl.env.JointTargetEnv`). The measured joint angles would not do: a finger pressing on the object
stops short of its goal, and the gap is the force that moves the object. The object pose of
the recordings is exact (privileged), as the learners' environment observes it. Where the environment's actions
change the goal (``RLEnvConfig.action="change"``), the labels are the changes that follow those goals and the
observations hold the goal before each change (:func:`change_actions`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dime_cli.episodes import schema as S
from dime_cli.episodes.reader import Episode, episode_files, open_episode
from dime_cli.errors import DimeError
from dime_cli.rl.env import JointTargetEnv, changed, observation_vector


@dataclass
class JointDemos:
    """Demonstrations on the environment's grid, episodes concatenated."""

    obs: np.ndarray
    """(N, the environment's ``obs_dim``) observations (with the turn: from each episode's first row)."""
    actions: np.ndarray
    """(N, 16) normalized joint targets."""
    episode: np.ndarray
    """(N,) episode index of each row."""
    seeds: list[int]
    """Reset seed of each episode (from its metadata; -1 when unknown)."""

    @property
    def n_episodes(self) -> int:
        """Number of episodes."""
        return len(self.seeds)


def _interp(t: np.ndarray, times: np.ndarray, values: np.ndarray) -> np.ndarray:
    return np.stack([np.interp(t, times, values[:, j]) for j in range(values.shape[1])], axis=1)


def _pose_rows(episode: Episode) -> tuple[np.ndarray, np.ndarray]:
    times, rows = [], []
    for t, m in episode.messages(S.OBJECT):
        p, o = m["pose"]["position"], m["pose"]["orientation"]
        times.append(t)
        rows.append([p["x"], p["y"], p["z"], o["w"], o["x"], o["y"], o["z"]])
    return np.asarray(times), np.asarray(rows, dtype=float)


def episode_demo(episode: Episode, env: JointTargetEnv, lead: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(obs (n, obs_dim), actions (n, 16)) of one episode on the environment's action grid."""
    tq, q, _, _ = episode.joint_states()
    tt, tips = episode.fingertips()
    tp, pose = _pose_rows(episode)
    if min(len(tq), len(tt), len(tp)) < 2:
        raise DimeError(f"{episode.path}: too few joint-state, fingertip or object-pose messages for a demonstration")
    if q.shape[1] != 16:
        raise DimeError(f"{episode.path}: expected 16 joint angles per joint state, got {q.shape[1]}")
    dt = 1.0 / env.config.action_hz
    end = min(tq[-1], tt[-1], tp[-1])
    grid = np.arange(max(tq[0], tt[0], tp[0]), end + 1e-9, dt)
    qg = _interp(grid, tq, q)
    tips_g = _interp(grid, tt, tips.reshape(len(tt), 12))
    pose_g = _interp(grid, tp, pose)
    quat = pose_g[:, 3:] / np.linalg.norm(pose_g[:, 3:], axis=1, keepdims=True)
    tg, g = _ik_goals(episode, env, q[0])
    ahead = np.minimum(grid + lead * dt, tg[-1])
    actions = np.stack([env.action_from_goal(row) for row in _interp(ahead, tg, g)])
    held = None
    if env.config.observes_goal:
        actions, held = change_actions(actions, env.config.change_scale)
        held = np.stack([env.goal_from_action(row) for row in held])
    state = np.concatenate([tips_g, pose_g[:, :3]], axis=1)
    obs = observation_vector(state, qg, quat, None, env.config.turn, held)
    return obs.astype(np.float32), actions.astype(np.float32)


def change_actions(goals: np.ndarray, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """The change actions (n, 16) that follow the normalized goals ``goals`` (n, 16) from the posture (0) as
    closely as changes of at most ``scale`` per step can, and the normalized goal held before each of them: each
    action is the step to its goal divided by ``scale``, clipped to [-1, 1], so the labels and the goals observed
    with them are what the environment would do with those actions."""
    now = np.zeros(goals.shape[1])
    actions, held = [], []
    for goal in np.asarray(goals, dtype=np.float64):
        held.append(now)
        a = np.clip((goal - now) / scale, -1.0, 1.0)
        actions.append(a)
        now = changed(now, a, scale)
    return np.asarray(actions), np.asarray(held)


def _ik_goals(episode: Episode, env: JointTargetEnv, q0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(times, joint goals (N, 16)) of the recorded fingertip targets through the controller's IK."""
    times, targets = episode.fingertip_targets()
    if len(times) < 1:
        raise DimeError(f"{episode.path}: no {S.TARGETS} messages to take the actions from")
    ik, seed = env.sim.controller.ik, np.asarray(q0, dtype=float)
    goals = []
    for tips in targets:
        seed = np.clip(ik.solve(tips, seed).q, env.lower, env.upper)
        goals.append(seed)
    return times, np.asarray(goals)


def load_joint_demos(path: Path, env: JointTargetEnv, lead: int = 1, limit: int | None = None) -> JointDemos:
    """Every successful episode of the environment's task under ``path`` (a folder or one .mcap)."""
    files = episode_files(path, include_partial=False) if Path(path).is_dir() else [Path(path)]
    obs: list[np.ndarray] = []
    acts: list[np.ndarray] = []
    ep: list[np.ndarray] = []
    seeds: list[int] = []
    for f in files:
        e = open_episode(f)
        if e.meta.get("task") != env.config.task:
            raise DimeError(f"{f}: an episode of task '{e.meta.get('task')}', not '{env.config.task}'")
        if e.success is False:
            continue
        o, a = episode_demo(e, env, lead)
        obs.append(o)
        acts.append(a)
        ep.append(np.full(len(o), len(seeds)))
        seeds.append(int(e.meta.get("seed", -1) or -1))
        if limit is not None and len(seeds) >= limit:
            break
    if not seeds:
        raise DimeError(f"{path}: no successful '{env.config.task}' episodes to learn from")
    return JointDemos(np.concatenate(obs), np.concatenate(acts), np.concatenate(ep), seeds)


def bundled_demos(task: str) -> Path:
    """The folder of scripted demonstrations shipped for ``task``."""
    path = Path(__file__).resolve().parent.parent / "learn" / "data" / task
    if not path.is_dir():
        raise DimeError(f"no bundled demonstrations for task '{task}': give --data")
    return path
