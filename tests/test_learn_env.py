"""The Gymnasium environments: registered, check_env clean, seeded resets repeat, actions map to metres."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium", reason="the learn extra (gymnasium) is not installed")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from dime_cli.learn.env import ENV_IDS, action_from_targets, targets_from_action  # noqa: E402


@pytest.mark.parametrize("env_id", ["dime/Rotate-v0", "dime/Spin-v0"])
def test_check_env_is_clean(env_id: str) -> None:
    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any checker warning fails the test
        check_env(env.unwrapped)
    env.close()


def test_every_id_is_registered_and_image_observations() -> None:
    assert all(i in gym.registry for i in ENV_IDS)
    env = gym.make("dime/Flip-v0", image_size=32, render_mode="rgb_array")
    obs, info = env.reset(seed=3)
    assert obs["state"].shape == (15,) and obs["image"].shape == (32, 32, 3) and info["task"] == "flip"
    obs2, _ = env.reset(seed=3)
    np.testing.assert_array_equal(obs["state"], obs2["state"])
    home = action_from_targets(obs["state"][:12])
    obs, reward, terminated, truncated, info = env.step(home)
    assert set(info["terms"]) >= {"position", "orientation", "total"} and reward == info["terms"]["total"]
    assert env.render().shape == (240, 240, 3)
    env.close()


def test_action_mapping_round_trip() -> None:
    t = np.array([0.1, -0.05, 0.06] * 4)
    np.testing.assert_allclose(targets_from_action(action_from_targets(t)), t, atol=1e-6)
