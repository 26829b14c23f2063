"""The learners' environment: the joint-target action map, the fixed horizon, held-out seeds, named rewards."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from dime_cli.errors import ConfigError
from dime_cli.rl.env import (
    ACTION_DIM,
    GOAL_DIM,
    OBS_DIM,
    JointTargetEnv,
    RLEnvConfig,
    changed,
    episode_seed,
    turn,
)


@pytest.fixture(scope="module")
def env() -> JointTargetEnv:
    return JointTargetEnv(RLEnvConfig(task="flip", horizon_s=0.3))


def test_the_action_map_reaches_both_limits_and_round_trips(env: JointTargetEnv) -> None:
    np.testing.assert_allclose(env.goal_from_action(np.zeros(ACTION_DIM)), env.posture)
    np.testing.assert_allclose(env.goal_from_action(np.ones(ACTION_DIM)), env.upper)
    np.testing.assert_allclose(env.goal_from_action(-np.ones(ACTION_DIM)), env.lower)
    a = np.random.default_rng(0).uniform(-1, 1, ACTION_DIM)
    np.testing.assert_allclose(env.action_from_goal(env.goal_from_action(a)), a, atol=1e-12)
    np.testing.assert_allclose(env.goal_from_action(5 * np.ones(ACTION_DIM)), env.upper)  # clipped


def test_fixed_horizon_named_terms_and_the_zero_action_holds(env: JointTargetEnv) -> None:
    obs, info = env.reset(seed=3)
    assert obs.shape == (OBS_DIM,) and obs.dtype == np.float32 and info["seed"] == 3
    q0 = obs[15:31].copy()
    steps, truncated = 0, False
    while not truncated:
        obs, reward, terminated, truncated, info = env.step(np.zeros(ACTION_DIM))
        steps += 1
        assert not terminated
        assert set(info["terms"]) >= {"position", "orientation", "success", "dropped", "total"}
        assert reward == pytest.approx(info["terms"]["total"])
    assert steps == env.config.steps == 3
    np.testing.assert_allclose(obs[15:31], q0, atol=0.05)  # the hand held its posture
    summary = info["episode_summary"]
    assert summary["success"] is False and summary["terms"]["total"] == pytest.approx(summary["return"])


def test_training_seeds_never_reach_the_evaluation_seeds(env: JointTargetEnv) -> None:
    assert min(episode_seed(s, k) for s in (0, 9, 999) for k in (0, 5000)) >= 10**6
    env.seed_training(7, 2)
    env.reset()
    assert env.episode_index == 3
    env.sequence_only = True
    _, info = env.reset(seed=1)  # a vector env's own seed is ignored in sequence mode
    assert info["seed"] == episode_seed(7, 3)
    env.sequence_only = False


def test_bad_rates_are_refused() -> None:
    with pytest.raises(ConfigError, match="action_hz"):
        RLEnvConfig(action_hz=7.0)
    with pytest.raises(ConfigError, match="horizon_s"):
        RLEnvConfig(horizon_s=0.0)


def test_the_turn_is_the_rotation_from_the_start_continuous_past_a_half_turn() -> None:
    q0 = np.random.default_rng(1).normal(size=4)
    q0 /= np.linalg.norm(q0)
    rows = []
    for deg in (0.0, 120.0, 180.0, 270.0):
        r = np.array([np.cos(np.radians(deg) / 2), 0.0, 0.0, np.sin(np.radians(deg) / 2)])  # about world z
        q = np.zeros(4)
        mujoco.mju_mulQuat(q, r, q0)
        np.testing.assert_allclose(turn(q, q0), r, atol=1e-12)
        rows.append(q)
    got = turn(np.stack(rows), np.broadcast_to(q0, (4, 4)))
    np.testing.assert_allclose(got[:, 3], np.sin(np.radians([0, 120, 180, 270]) / 2), atol=1e-12)  # no wrap at 180


def test_spin_observes_the_knob_turn_since_the_reset_whatever_its_start() -> None:
    env = JointTargetEnv(RLEnvConfig(task="spin", horizon_s=0.2, turn=True))
    assert env.observation_space.shape == (OBS_DIM + 4,)
    for seed in (4, 5):
        obs, _ = env.reset(seed=seed)
        np.testing.assert_allclose(obs[35:], [1, 0, 0, 0], atol=1e-6)  # no turn yet, whatever the knob's angle
        sim = env.sim
        sim.data.qpos[sim.task.hinge_qpos] += np.radians(100.0)  # turn the knob 100 degrees by hand
        mujoco.mj_forward(sim.model, sim.data)
        w = float(env.observe()[35])
        assert np.degrees(2 * np.arccos(min(1.0, abs(w)))) == pytest.approx(100.0, abs=0.1)
    env.close()


def test_a_change_action_moves_the_held_goal_and_the_goal_is_observed() -> None:
    cfg = RLEnvConfig(task="flip", horizon_s=0.3, action="change", change_scale=0.5)
    env = JointTargetEnv(cfg)
    try:
        obs, _ = env.reset(seed=3)
        assert cfg.obs_dim == OBS_DIM + GOAL_DIM == obs.shape[0]
        np.testing.assert_allclose(obs[-GOAL_DIM:], env.posture, atol=1e-6)  # the reset holds the posture
        obs, *_ = env.step(np.zeros(ACTION_DIM))  # a zero change holds the goal
        np.testing.assert_allclose(obs[-GOAL_DIM:], env.posture, atol=1e-6)
        a = np.linspace(-1.0, 1.0, ACTION_DIM)
        obs, *_ = env.step(a)
        np.testing.assert_allclose(env.action_from_goal(obs[-GOAL_DIM:]), 0.5 * a, atol=1e-6)
        np.testing.assert_allclose(obs[-GOAL_DIM:], env.sim.controller.q_goal, atol=1e-6)
        obs, *_ = env.step(3 * a)  # clipped to +-1 per step, then to the box
        expected = np.clip(0.5 * a + 0.5 * np.clip(3 * a, -1, 1), -1, 1)
        np.testing.assert_allclose(env.action_from_goal(obs[-GOAL_DIM:]), expected, atol=1e-6)
    finally:
        env.close()
    np.testing.assert_allclose(changed(np.full(ACTION_DIM, 0.9), np.ones(ACTION_DIM), 0.5), np.ones(ACTION_DIM))


def test_bad_action_kinds_are_refused() -> None:
    with pytest.raises(ConfigError, match="action: expected one of goal, change, got 'delta'"):
        RLEnvConfig(action="delta")
    with pytest.raises(ConfigError, match="change_scale"):
        RLEnvConfig(action="change", change_scale=0.0)
