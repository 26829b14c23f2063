"""Demonstrations: slicing by episode, the action shift, npz round trips, bad shapes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dime_cli.episodes.reader import Episode
from dime_cli.errors import DimeError
from dime_cli.learn.benchmark import DATA_DIR
from dime_cli.learn.dataset import Demonstrations, load_demonstrations
from tests.learn_synthetic import demonstrations


def test_first_and_slices() -> None:
    demo = demonstrations(episodes=3, length=10)
    assert demo.n_episodes == 3 and [s.stop - s.start for s in demo.episode_slices()] == [10, 10, 10]
    two = demo.first(2)
    assert two.n_episodes == 2 and len(two.states) == 20
    with pytest.raises(DimeError, match="asked for 4 demonstrations of 'rotate', only 3 exist"):
        demo.first(4)


def test_shift_pairs_each_state_with_the_next_action_within_its_episode() -> None:
    demo = demonstrations(episodes=2, length=5)
    sh = demo.shifted(1)
    np.testing.assert_array_equal(sh.actions[0], demo.actions[1])
    np.testing.assert_array_equal(sh.actions[4], demo.actions[4])  # an episode's end keeps its last action
    np.testing.assert_array_equal(sh.actions[5], demo.actions[6])  # never crosses into the next episode
    assert demo.shifted(0) is demo


def test_npz_round_trip(tmp_path: Path) -> None:
    demo = demonstrations(images=True, episodes=2, length=6)
    demo.save_npz(tmp_path / "d.npz")
    back = load_demonstrations(tmp_path / "d.npz", "rotate")
    np.testing.assert_array_equal(back.states, demo.states)
    np.testing.assert_array_equal(back.images, demo.images)
    assert back.image_quality == demo.image_quality == "full"  # synthetic arrays name no look: the legacy one
    flat = Demonstrations(demo.task, demo.states, demo.actions, demo.episode, demo.images, "flat")
    flat.save_npz(tmp_path / "flat.npz")
    assert load_demonstrations(tmp_path / "flat.npz").image_quality == "flat"
    assert flat.first(1).image_quality == flat.shifted(1).image_quality == "flat"
    with pytest.raises(DimeError, match=r"image_quality: expected one of full, smooth, flat, got 'glossy'"):
        Demonstrations(demo.task, demo.states, demo.actions, demo.episode, demo.images, "glossy")
    with pytest.raises(DimeError, match="the episodes are of task 'rotate', not 'flip'"):
        load_demonstrations(tmp_path / "d.npz", "flip")
    with pytest.raises(DimeError, match="expected a folder of .mcap episodes"):
        load_demonstrations(tmp_path / "nothing.txt")


def test_episodes_from_before_the_look_was_recorded_have_the_full_look() -> None:
    (first, *_) = sorted((DATA_DIR / "flip").glob("*.mcap"))  # the bundle: recorded before the key existed
    assert "robot_image_quality" not in Episode(first).meta
    old = load_demonstrations(first, "flip")
    assert old.image_quality == "full" and old.images is not None and old.images.shape[1:] == (48, 48, 3)


def test_bad_shapes() -> None:
    with pytest.raises(DimeError, match="expected states"):
        Demonstrations("rotate", np.zeros((3, 14)), np.zeros((3, 12)), np.zeros(3, dtype=int))


def test_an_episode_export_trains_directly(tmp_path: Path) -> None:
    """`dime replay --export npz DIR --out x.npz` then `dime train inn --data x.npz` (the export writes ``tasks``)."""
    from dime_cli.cli import main
    from dime_cli.learn.benchmark import DATA_DIR

    export = tmp_path / "flip.npz"
    assert main(["replay", "--export", "npz", str(DATA_DIR / "flip"), "--out", str(export)]) == 0
    demo = load_demonstrations(export)
    assert demo.task == "flip" and len(demo.states) == len(demo.episode) > 0
    policy = tmp_path / "inn.npz"
    assert main(["train", "inn", "--data", str(export), "--out", str(policy)]) == 0
    assert policy.stat().st_size > 0


def test_an_export_of_several_tasks_is_refused_in_one_line(tmp_path: Path) -> None:
    path = tmp_path / "mixed.npz"
    np.savez(
        path,
        states=np.zeros((3, 15)),
        actions=np.zeros((3, 12)),
        episode=np.array([0, 1, 1]),
        tasks=np.array(["flip", "spin"]),
    )
    with pytest.raises(DimeError, match=r"mixed\.npz: holds episodes of 2 tasks \(flip, spin\); export one task$"):
        load_demonstrations(path)
