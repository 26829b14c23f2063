"""RL sampling on the rollout runner: the same jobs give the same episodes serially, in worker processes and on Ray;
the runner's episode is the Gymnasium environment's; draws and their log-probabilities are the Gaussian policy's."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from dime_cli.errors import ConfigError
from dime_cli.learn.baselines import HoldPolicy
from dime_cli.learn.nets import torch
from dime_cli.learn.runner import ProcessRunner, SerialRunner
from dime_cli.rl.env import ACTION_DIM, OBS_DIM, JointTargetEnv, RLEnvConfig
from dime_cli.rl.evaluate import baseline_arrays
from dime_cli.rl.gaussian import GaussianMLP
from dime_cli.rl.sampler import evaluation_jobs, sample

CFG = RLEnvConfig(task="flip", horizon_s=0.3)
"""Three-step episodes: the runners' equality does not need long ones."""


def _arrays(width: int = OBS_DIM) -> dict[str, np.ndarray]:
    pol = GaussianMLP(width, ACTION_DIM, (8,), init_log_std=-0.5, seed=3)
    with torch.no_grad():
        pol.layers[-1].weight.mul_(30.0)  # a mean that depends on the observation
    return pol.arrays()


def _jobs() -> list:
    return [CFG.job(10 + i, 100 + i) for i in range(3)] + evaluation_jobs(CFG, 1)


def _same(a: list[dict], b: list[dict]) -> None:
    for x, y in zip(a, b, strict=True):
        for key in ("obs", "actions", "rewards"):
            np.testing.assert_array_equal(x[key], y[key])
        assert (x["success"], x["terms"], x["seed"]) == (y["success"], y["terms"], y["seed"])


def test_serial_and_process_runners_sample_the_same_episodes_bit_for_bit() -> None:
    arrays, jobs = _arrays(), _jobs()
    serial = SerialRunner()
    a = sample(serial, CFG, arrays, jobs)
    b = sample(serial, CFG, arrays, jobs[::-1])[::-1]  # order does not matter either
    with ProcessRunner(2) as pool:
        c = sample(pool, CFG, arrays, jobs)
    _same(a, b)
    _same(a, c)
    assert [e["seed"] for e in a] == [10, 11, 12, 0] and a[0]["obs"].shape == (3, OBS_DIM)
    assert a[0]["actions"].shape == (3, ACTION_DIM) and set(a[0]["terms"]) >= {"position", "total"}
    assert not np.array_equal(a[0]["actions"], a[1]["actions"])  # different seeds differ
    assert a[3]["log_probs"] is None and a[0]["log_probs"].shape == (3,)


@pytest.mark.parametrize("cfg", [CFG, replace(CFG, action="change", turn=True)], ids=["goal", "change+turn"])
def test_the_runners_episode_is_the_gym_envs_and_log_probs_are_the_policys(cfg: RLEnvConfig) -> None:
    arrays = _arrays(cfg.obs_dim)
    (ep,) = sample(SerialRunner(), cfg, arrays, [cfg.job(7, 5)])
    env = JointTargetEnv(cfg)
    try:
        obs, _ = env.reset(seed=7)
        rows, rewards = [obs], []
        for action in ep["actions"]:  # the sampled actions, replayed through the Gymnasium env
            obs, reward, _, truncated, info = env.step(action)
            rows.append(obs)
            rewards.append(reward)
    finally:
        env.close()
    assert truncated
    np.testing.assert_array_equal(ep["obs"], np.asarray(rows[:-1], dtype=np.float64))
    if cfg.observes_goal:  # the goal observed moves with the changes
        assert not np.allclose(ep["obs"][2, -16:], ep["obs"][0, -16:])
    np.testing.assert_array_equal(ep["rewards"], rewards)
    assert ep["terms"]["total"] == pytest.approx(info["episode_summary"]["return"])
    pol = GaussianMLP(cfg.obs_dim, ACTION_DIM, (8,), seed=0)
    pol.load_arrays(arrays)
    with torch.no_grad():
        expected = pol.log_prob(ep["obs"], ep["actions"]).numpy()
    np.testing.assert_allclose(ep["log_probs"], expected, rtol=1e-10)


def test_the_baselines_act_as_before_and_a_deterministic_policy_refuses_noise() -> None:
    (hold,) = sample(SerialRunner(), CFG, baseline_arrays("hold"), evaluation_jobs(CFG, 1))
    np.testing.assert_array_equal(hold["actions"], 0.0)  # deterministic: the mean action
    (rand,) = sample(SerialRunner(), CFG, baseline_arrays("random"), [CFG.job(0, 1)])
    assert 0.5 < np.std(rand["actions"]) < 1.5  # std 1 on the joint box
    with pytest.raises(ConfigError, match="needs a stochastic policy"):
        SerialRunner().run(HoldPolicy("flip"), [CFG.job(0, 1)])


def test_ray_samples_the_serial_episodes(local_ray: str) -> None:
    from dime_cli.learn.runner import RayRunner

    arrays, jobs = _arrays(), _jobs()
    serial = sample(SerialRunner(), CFG, arrays, jobs)
    with RayRunner(local_ray, workers=2) as runner:
        _same(serial, sample(runner, CFG, arrays, jobs))
