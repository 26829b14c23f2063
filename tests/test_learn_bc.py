"""BC and visual BC: they fit, round-trip through files, chunk, and refuse another task."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch", reason="the learn extra (torch) is not installed")

from dime_cli.errors import ConfigError, DimeError  # noqa: E402
from dime_cli.learn.bc import BCConfig, BCPolicy, VisualBCPolicy, chunk_targets  # noqa: E402
from dime_cli.learn.policy import Observation, load_policy  # noqa: E402
from tests.learn_synthetic import demonstrations  # noqa: E402


def test_paper_architecture() -> None:
    demo = demonstrations()
    policy = BCPolicy.train(demo, BCConfig(epochs=1))
    linear = [m for m in policy.net if m.__class__.__name__ == "Linear"]
    assert [(m.in_features, m.out_features) for m in linear] == [
        (15, 128),
        (128, 512),
        (512, 512),
        (512, 128),
        (128, 12),
    ]
    assert any(m.__class__.__name__ == "BatchNorm1d" for m in policy.net)
    assert np.all(policy.s_scale.mean == 0) and np.all(policy.s_scale.std == 1)  # no normalisation


def test_normalised_bc_fits_and_round_trips(tmp_path: Path) -> None:
    demo = demonstrations()
    policy = BCPolicy.train(demo, BCConfig(normalize=True, noise_std=0.001, epochs=60, hidden=[64, 64], batch_size=16))
    assert policy.losses[-1] < 0.5 * policy.losses[0]
    pred = np.stack([policy.act(Observation(s, "rotate")).ravel() for s in demo.states])
    assert np.sqrt(np.mean((pred - demo.actions) ** 2)) < 0.3 * demo.actions.std()
    policy.save(tmp_path / "bc.npz")
    loaded = load_policy(tmp_path / "bc.npz")
    for s in demo.states[:5]:
        np.testing.assert_array_equal(policy.act(Observation(s, "rotate")), loaded.act(Observation(s, "rotate")))
    with pytest.raises(DimeError, match="trained for task 'rotate' and refuses observations of task 'spin'"):
        loaded.act(Observation(demo.states[0], "spin"))


def test_chunking_executes_the_chunk_then_replans() -> None:
    demo = demonstrations()
    targets = chunk_targets(demo.actions, demo.episode, 3)
    end = demo.episode_slices()[0].stop - 1
    np.testing.assert_array_equal(targets[end], np.tile(demo.actions[end], 3))  # padded at the episode end
    np.testing.assert_array_equal(targets[0, 12:24], demo.actions[1])
    policy = BCPolicy.train(demo, BCConfig(normalize=True, chunk=3, epochs=2, hidden=[32]))
    obs = Observation(demo.states[0], "rotate")
    first = [policy.act(obs) for _ in range(3)]
    assert not np.allclose(first[0], first[1])  # the chunk's steps differ
    np.testing.assert_array_equal(policy.act(obs), first[0])  # a new chunk from the same state
    policy.reset()
    np.testing.assert_array_equal(policy.act(obs), first[0])


def test_visual_bc(tmp_path: Path) -> None:
    demo = demonstrations(images=True, episodes=2)
    policy = VisualBCPolicy.train(demo, BCConfig(epochs=2, image_size=32, batch_size=16))
    obs = Observation(demo.states[0], "rotate", demo.images[0])
    assert policy.act(obs).shape == (4, 3)
    policy.save(tmp_path / "vbc.npz")
    np.testing.assert_array_equal(load_policy(tmp_path / "vbc.npz").act(obs), policy.act(obs))
    with pytest.raises(DimeError, match="needs observation.image"):
        policy.act(Observation(demo.states[0], "rotate"))
    with pytest.raises(ConfigError, match="needs robot images"):
        VisualBCPolicy.train(demonstrations(), BCConfig(epochs=1))


@pytest.mark.parametrize("visual", [False, True])
def test_a_training_seed_gives_one_network_whatever_ran_before(visual: bool) -> None:
    """The initial weights come from the config's seed, not from torch's global generator as earlier work left it
    (a table trains its networks one after the other in one process)."""
    import torch

    demo = demonstrations(images=visual, episodes=2)
    learner = VisualBCPolicy if visual else BCPolicy
    config = {"epochs": 1, "batch_size": 16, "image_size": 32} if visual else {"epochs": 1, "hidden": [32]}
    first = learner.train(demo, BCConfig(seed=3, **config))
    torch.rand(1000)  # other work draws from the global generator
    again = learner.train(demo, BCConfig(seed=3, **config))
    other = learner.train(demo, BCConfig(seed=4, **config))
    weights = [p.detach().numpy() for p in first.net.parameters()]
    assert all(np.array_equal(a, p.detach().numpy()) for a, p in zip(weights, again.net.parameters(), strict=True))
    assert not all(np.array_equal(a, p.detach().numpy()) for a, p in zip(weights, other.net.parameters(), strict=True))
