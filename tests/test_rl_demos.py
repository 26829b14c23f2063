"""Recorded episodes in the joint-target space: shapes, and the converted actions still solve the task."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dime_cli.errors import DimeError
from dime_cli.rl.demos import bundled_demos, change_actions, load_joint_demos
from dime_cli.rl.env import OBS_DIM, JointTargetEnv, RLEnvConfig, changed


def _replay(env: JointTargetEnv, actions: np.ndarray, seed: int) -> bool:
    """Open-loop replay of one demonstration's actions for the environment's whole horizon; success?"""
    env.reset(seed=seed)
    info: dict = {}
    for k in range(env.config.steps):
        _, _, _, _, info = env.step(actions[min(k, len(actions) - 1)])
    return bool(info["episode_summary"]["success"])


def test_the_horizon_lets_the_slowest_demonstrated_spin_succeed() -> None:
    env = JointTargetEnv(RLEnvConfig(task="spin"))
    demos = load_joint_demos(bundled_demos("spin"), env, limit=6)
    slow = demos.actions[demos.episode == 5]  # one of the three of 30 that need more than 6 s
    assert _replay(env, slow, demos.seeds[5])
    short = JointTargetEnv(RLEnvConfig(task="spin", horizon_s=6.0))
    assert not _replay(short, slow, demos.seeds[5])


def test_replaying_the_converted_actions_flips_the_block() -> None:
    env = JointTargetEnv(RLEnvConfig(task="flip"))
    demos = load_joint_demos(bundled_demos("flip"), env, limit=2)
    assert demos.n_episodes == 2 and demos.obs.shape[1] == OBS_DIM and demos.actions.shape[1] == 16
    assert np.all(np.abs(demos.actions) <= 1)
    acts = demos.actions[demos.episode == 0]
    obs, _ = env.reset(seed=demos.seeds[0])
    # The hand starts in the recorded posture (the block's start pose follows the task's current reset ranges).
    np.testing.assert_allclose(obs[15:31], demos.obs[demos.episode == 0][0][15:31], atol=1e-3)
    assert _replay(env, acts, demos.seeds[0])
    # The hold baseline from the same start does not flip it.
    assert not _replay(env, np.zeros((1, 16)), demos.seeds[0])


def test_episodes_of_another_task_are_refused(tmp_path: Path) -> None:
    env = JointTargetEnv(RLEnvConfig(task="spin", horizon_s=0.2))
    with pytest.raises(DimeError, match="not 'spin'"):
        load_joint_demos(bundled_demos("flip"), env, limit=1)
    with pytest.raises(DimeError, match="no successful 'spin' episodes"):
        load_joint_demos(tmp_path, env)


def test_change_labels_follow_the_goals_as_the_environment_would() -> None:
    rng = np.random.default_rng(0)
    goals = np.clip(np.cumsum(rng.normal(0, 0.4, (40, 16)), axis=0), -1, 1)
    actions, held = change_actions(goals, 0.5)
    assert np.all(np.abs(actions) <= 1) and np.array_equal(held[0], np.zeros(16))
    now = np.zeros(16)
    for a, h, g in zip(actions, held, goals, strict=True):  # replayed through the environment's own rule
        np.testing.assert_array_equal(h, now)
        now = changed(now, a, 0.5)
        reachable = np.abs(g - h) <= 0.5
        np.testing.assert_allclose(now[reachable], g[reachable], atol=1e-12)  # a reachable goal is reached
        assert np.all(np.abs(g - now)[~reachable] < np.abs(g - h)[~reachable])  # a far one is approached


def test_change_demonstrations_observe_the_goal_and_their_replay_spins_the_knob() -> None:
    env = JointTargetEnv(RLEnvConfig(task="spin", action="change"))
    try:
        demos = load_joint_demos(bundled_demos("spin"), env, limit=1)
        assert demos.obs.shape[1] == OBS_DIM + 16
        np.testing.assert_allclose(demos.obs[0, -16:], env.posture, atol=1e-6)  # the episode starts at the posture
        assert _replay(env, demos.actions, demos.seeds[0])
        assert not _replay(env, np.zeros((1, 16)), demos.seeds[0])
    finally:
        env.close()
