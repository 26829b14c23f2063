"""The Gaussian MLP: numpy and torch agree, log-probabilities and KL are the textbook ones, files round-trip."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dime_cli.errors import ConfigError
from dime_cli.learn.nets import torch
from dime_cli.learn.policy import Observation, save_npz
from dime_cli.rl.arrays import GaussianPolicy, numpy_mean
from dime_cli.rl.env import OBS_DIM, TURN_DIM, observation_vector
from dime_cli.rl.gaussian import GaussianMLP, load_policy_arrays, save_policy


def test_numpy_forward_log_prob_and_kl() -> None:
    pol = GaussianMLP(5, 3, (7, 6), init_log_std=-0.3, seed=4)
    obs = np.random.default_rng(0).normal(size=(9, 5))
    act = np.random.default_rng(1).normal(size=(9, 3))
    with torch.no_grad():
        mean = pol(torch.as_tensor(obs))
        np.testing.assert_allclose(numpy_mean(pol.arrays(), obs), mean.numpy(), rtol=1e-12)
        ref = torch.distributions.Normal(mean, torch.exp(pol.log_std)).log_prob(torch.as_tensor(act)).sum(-1)
        np.testing.assert_allclose(pol.log_prob(obs, act).numpy(), ref.numpy(), rtol=1e-12)
        assert float(pol.kl_from(torch.as_tensor(obs), mean, pol.log_std.clone())) == pytest.approx(0.0, abs=1e-12)
    flat = pol.flat()
    other = GaussianMLP(5, 3, (7, 6), seed=5)
    other.set_flat(flat)
    np.testing.assert_array_equal(other.flat(), flat)


def test_policy_files_round_trip_and_other_kinds_are_refused(tmp_path: Path) -> None:
    pol = GaussianMLP(OBS_DIM, 16, (4,), seed=0)
    save_policy(tmp_path / "p.npz", pol.arrays(), {"task": "flip", "action_hz": 10.0}, "dapg")
    config, arrays = load_policy_arrays(tmp_path / "p.npz")
    assert config["method"] == "dapg" and config["env"]["task"] == "flip"
    assert all(np.array_equal(arrays[k], v) for k, v in pol.arrays().items())
    save_npz(tmp_path / "inn.npz", "inn", "flip", {}, {"x": np.zeros(1)})
    with pytest.raises(ConfigError, match="is a 'inn' policy, expected 'rl'"):
        load_policy_arrays(tmp_path / "inn.npz")

    narrow = GaussianMLP(OBS_DIM, 16, (4,), seed=0).arrays()  # a file whose width is not its environment's
    save_npz(tmp_path / "old.npz", "rl", "flip", {"method": "dapg", "env": {"task": "flip", "turn": True}}, narrow)
    with pytest.raises(
        ConfigError,
        match="for a 35-d observation; its environment .with the object's turn, without the joint goal. observes 39",
    ):
        GaussianPolicy.load(tmp_path / "old.npz")
    save_npz(tmp_path / "change.npz", "rl", "spin", {"method": "bcrl", "env": {"action": "change"}}, narrow)
    with pytest.raises(ConfigError, match="without the object's turn, with the joint goal. observes 51"):
        GaussianPolicy.load(tmp_path / "change.npz")


def test_the_policy_measures_the_turn_from_the_first_observation_after_a_reset() -> None:
    arrays = GaussianMLP(OBS_DIM + TURN_DIM, 16, (6,), seed=2).arrays()
    pol = GaussianPolicy("spin", arrays, {"env": {"turn": True}})
    rng = np.random.default_rng(3)

    def observation() -> Observation:
        q = rng.normal(size=4)
        return Observation(
            rng.normal(size=15), "spin", joints=rng.normal(size=16), object_quaternion=q / np.linalg.norm(q)
        )

    first, later = observation(), observation()
    pol.reset()
    pol.act(first)
    expected = observation_vector(later.state, later.joints, later.object_quaternion, first.object_quaternion, True)
    np.testing.assert_allclose(pol.act(later), numpy_mean(arrays, expected))
    pol.reset()  # a new episode starts at ``later``: no turn
    fresh = observation_vector(later.state, later.joints, later.object_quaternion, None, True)
    np.testing.assert_allclose(fresh[35:], [1, 0, 0, 0], atol=1e-6)
    np.testing.assert_allclose(pol.act(later), numpy_mean(arrays, fresh))
