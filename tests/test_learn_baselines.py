"""The trivial baselines: hold, random (seeded by the episode's first observation) and open-loop replay."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dime_cli.errors import ConfigError
from dime_cli.learn.baselines import HoldPolicy, RandomPolicy, ReplayPolicy, baseline_policy
from dime_cli.learn.policy import Observation, load_policy


def _obs(x: float = 0.0) -> Observation:
    return Observation(np.arange(15, dtype=float) * 0.01 + x, "flip")


def test_hold_keeps_the_first_fingertips_until_reset() -> None:
    policy = HoldPolicy("flip")
    first = policy.act(_obs())
    assert np.array_equal(first, _obs().fingertips)
    assert np.array_equal(policy.act(_obs(0.5)), first)
    policy.reset()
    assert np.array_equal(policy.act(_obs(0.5)), _obs(0.5).fingertips)


def test_random_stays_in_its_box_and_is_seeded_by_the_first_observation() -> None:
    low, high = np.zeros(12), np.linspace(0.01, 0.12, 12)
    policy = RandomPolicy("flip", low, high)
    a = np.array([policy.act(_obs()) for _ in range(200)]).reshape(200, 12)
    assert np.all(a >= low) and np.all(a <= high) and np.all(a.max(0) - a.min(0) > 0.8 * (high - low))
    policy.reset()
    again = np.array([policy.act(_obs()) for _ in range(200)]).reshape(200, 12)
    policy.reset()
    other = np.array([policy.act(_obs(0.001)) for _ in range(200)]).reshape(200, 12)
    assert np.array_equal(a, again) and not np.array_equal(a, other)


def test_replay_plays_its_sequence_then_holds_the_last_action() -> None:
    actions = np.arange(36, dtype=float).reshape(3, 12)
    policy = ReplayPolicy("flip", actions)
    out = [policy.act(_obs()).reshape(12) for _ in range(5)]
    assert np.array_equal(np.array(out), actions[[0, 1, 2, 2, 2]])
    policy.reset()
    assert np.array_equal(policy.act(_obs()).reshape(12), actions[0])


@pytest.mark.parametrize("name", ["hold", "random", "replay"])
def test_baselines_round_trip_through_a_policy_file(name: str, tmp_path: Path) -> None:
    policy = baseline_policy(name, "flip")
    path = tmp_path / f"{name}.npz"
    policy.save(path)
    loaded = load_policy(path)
    assert type(loaded) is type(policy) and loaded.task == "flip"
    assert np.array_equal(loaded.act(_obs()), policy.act(_obs()))


def test_replay_and_unknown_names_are_one_line_errors() -> None:
    with pytest.raises(ConfigError, match=r"^unknown baseline 'noop' \(baselines: hold, random, replay\)$"):
        baseline_policy("noop", "flip")
    with pytest.raises(ConfigError, match=r"^--episode: expected 0\.\.\d+ \(.*flip has \d+\), got 99$"):
        baseline_policy("replay", "flip", episode=99)


# ---- on every task: the blind baselines fail where the scripted (closed-loop) operator succeeds ----

LIMITS = {"flip": 5.0, "spin": 8.0, "rotate": 20.0}
"""Shorter time limits than the tasks' own keep this fast; each is longer than the scripted operator needs here."""
SEEDS = 9000
"""Two evaluation seeds from the range the reported figures use (never used to tune anything)."""
REPLAY_TRIALS = {"spin": 4, "rotate": 2}
"""Tasks on which open-loop replay of demonstration 0 is asserted to fail too, and on how many seeds from
``SEEDS`` (the scripted operator succeeds on the same ones): on spin the knob's start puts demonstration 0's strokes
beside the pegs, and they leave the knob at demonstration 0's goal, not at the one this reset drew. On rotate replay
still solves 7 of the 20 seeds 9000-9019 (with the 30 bundled demonstrations), though not these two (it turns the
cube 69 and 19 degrees in 30 s there)."""


@pytest.mark.parametrize("task", list(LIMITS))
def test_hold_and_random_fail_where_the_scripted_operator_succeeds(task: str) -> None:
    from dime_cli.learn.evaluate import evaluate
    from dime_cli.learn.runner import ProcessRunner
    from dime_cli.learn.scripted import ScriptedPolicy

    options = {"time_limit": LIMITS[task]}
    trials = REPLAY_TRIALS.get(task, 2)
    # Open-loop replay of demonstration 0 is not asserted on flip here: it still lands the blocks that lie on
    # demonstration 0's side of the line (docs/learning.md); the off-line blocks are asserted below.
    with ProcessRunner(2) as runner:
        names = ("hold", "random", "replay") if task in REPLAY_TRIALS else ("hold", "random")
        for name in names:
            r = evaluate(baseline_policy(name, task), task, trials, SEEDS, options, runner=runner)
            assert r.successes == 0, (name, [(t.outcome, t.angle_deg) for t in r.trials])
        r = evaluate(ScriptedPolicy(task, 30.0), task, trials, SEEDS, options, action_hz=30.0, runner=runner)
        assert r.successes == trials, [(t.outcome, t.time) for t in r.trials]


def _off_line_flip_seeds(count: int, off: float = 0.02) -> list[int]:
    """The first ``count`` evaluation seeds whose flip reset lays the block more than ``off`` (m) off the middle
    finger's line: chosen from the reset alone, before any policy runs."""
    import mujoco

    from dime_cli.hand.description import load_hand
    from dime_cli.tasks import make_task

    task = make_task("flip")
    model = task.build(load_hand("allegro_right"))
    data = mujoco.MjData(model)
    seeds = [s for s in range(SEEDS, SEEDS + 20) if abs(task.reset(data, s).position[1]) > off]
    return seeds[:count]


def test_replay_misses_an_off_line_flip_that_the_scripted_operator_lands() -> None:
    """A block laid 2-3 cm off the middle finger's line lands where it lay in y unless the swing is aimed at it:
    demonstration 0's swing (aimed for its own block, 6 mm off the line) leaves it outside the 2 cm circle, the
    scripted operator's aimed swing lands it inside."""
    from dime_cli.learn.evaluate import evaluate
    from dime_cli.learn.runner import ProcessRunner
    from dime_cli.learn.scripted import ScriptedPolicy

    seeds = _off_line_flip_seeds(3)
    assert len(seeds) == 3
    options = {"time_limit": LIMITS["flip"]}
    with ProcessRunner(2) as runner:
        for seed in seeds:
            r = evaluate(baseline_policy("replay", "flip"), "flip", 1, seed, options, runner=runner)
            assert r.successes == 0, (seed, [t.outcome for t in r.trials])
            r = evaluate(ScriptedPolicy("flip", 30.0), "flip", 1, seed, options, action_hz=30.0, runner=runner)
            assert r.successes == 1, (seed, [(t.outcome, t.time) for t in r.trials])
