"""VINN: softmax-weighted neighbours on embeddings, exact recall of a training image, save/load."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch", reason="the learn extra (torch) is not installed")

from dime_cli.errors import DimeError  # noqa: E402
from dime_cli.learn.byol import BYOLConfig  # noqa: E402
from dime_cli.learn.dataset import Demonstrations  # noqa: E402
from dime_cli.learn.policy import Observation, load_policy, read_npz, save_npz  # noqa: E402
from dime_cli.learn.vinn import VINNConfig, VINNPolicy, softmax_average  # noqa: E402
from tests.learn_synthetic import demonstrations  # noqa: E402

TINY = BYOLConfig(image_size=32, width=8, embed_dim=32, hidden_dim=64, proj_dim=32, epochs=2, batch_size=16)


def test_softmax_weights_favour_the_closer() -> None:
    actions = np.stack([np.zeros(12), np.ones(12)])
    np.testing.assert_allclose(softmax_average(actions, np.array([0.0, 1.0]), 1.0), np.full(12, 1 / (1 + np.e)))
    np.testing.assert_allclose(softmax_average(actions, np.array([0.0, 0.0]), 1.0), np.full(12, 0.5))


def test_vinn_recalls_and_round_trips(tmp_path: Path) -> None:
    demo = demonstrations(images=True, episodes=2, length=20)
    policy = VINNPolicy.train(demo, VINNConfig(k=1, byol=TINY))
    i = 7
    obs = Observation(demo.states[i], "rotate", demo.images[i])
    got = policy.act(obs).ravel()
    same = np.flatnonzero((demo.images == demo.images[i]).all(axis=(1, 2, 3)))
    assert any(np.array_equal(got, demo.actions[j]) for j in same)
    policy.save(tmp_path / "vinn.npz")
    loaded = load_policy(tmp_path / "vinn.npz")
    assert isinstance(loaded, VINNPolicy) and loaded.config.byol == TINY
    np.testing.assert_array_equal(loaded.act(obs), policy.act(obs))
    with pytest.raises(DimeError, match="trained for task 'rotate'"):
        loaded.act(Observation(demo.states[i], "flip", demo.images[i]))


def test_an_image_policy_observes_the_look_it_was_trained_on(tmp_path: Path) -> None:
    demo = demonstrations(images=True, episodes=2, length=10)
    flat = Demonstrations(demo.task, demo.states, demo.actions, demo.episode, demo.images, "flat")
    policy = VINNPolicy.train(flat, VINNConfig(k=1, byol=TINY))
    policy.save(tmp_path / "vinn.npz")
    assert load_policy(tmp_path / "vinn.npz").image_quality == "flat"
    # A file written before the look was recorded: its images had the full look.
    meta, arrays = read_npz(tmp_path / "vinn.npz")
    del meta["config"]["source_image_quality"]
    save_npz(tmp_path / "old.npz", meta["kind"], meta["task"], meta["config"], arrays)
    old = load_policy(tmp_path / "old.npz")
    assert old.image_quality == "full" and VINNPolicy.train(demo, VINNConfig(k=1, byol=TINY)).image_quality == "full"
