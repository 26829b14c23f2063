"""The rollout runner: serial, worker processes and Ray return the same results, in job order, for the same seeds."""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from dime_cli.errors import ConfigError, DimeError
from dime_cli.learn.baselines import RandomPolicy
from dime_cli.learn.policy import Observation
from dime_cli.learn.rollout import SimConfig
from dime_cli.learn.runner import ProcessRunner, RolloutJob, SerialRunner, make_runner
from dime_cli.learn.scripted import ScriptedPolicy

SHORT = {"time_limit": 0.6}
"""Short episodes: the runners' equality does not need long ones."""


def _jobs(seeds: list[int], trajectory: bool = False) -> list[RolloutJob]:
    return [RolloutJob("flip", s, SHORT, SimConfig(action_hz=5.0), trajectory) for s in seeds]


def _policy() -> RandomPolicy:
    return RandomPolicy("flip", np.full(12, -0.02), np.full(12, 0.12))


def _same(a, b) -> None:
    assert [r.trial for r in a] == [r.trial for r in b]
    for x, y in zip(a, b, strict=True):
        if x.trajectory is not None:
            assert np.array_equal(x.trajectory.states, y.trajectory.states)
            assert np.array_equal(x.trajectory.actions, y.trajectory.actions)
            assert np.array_equal(x.trajectory.rewards, y.trajectory.rewards)


def test_an_episode_depends_only_on_its_seed() -> None:
    serial = SerialRunner()
    forward = serial.run(_policy(), _jobs([3, 4], trajectory=True))
    backward = serial.run(_policy(), _jobs([4, 3], trajectory=True))
    _same(forward, backward[::-1])
    assert [r.trial.seed for r in forward] == [3, 4]
    t = forward[0].trajectory
    assert t is not None and t.states.shape[1] == 15 and t.actions.shape[1] == 12
    assert len(t.rewards) == len(t.actions) == len(t.terms["position"])
    assert not np.array_equal(t.states, forward[1].trajectory.states)  # another seed, another episode


def test_worker_processes_return_the_serial_results_in_job_order() -> None:
    jobs = _jobs([11, 12, 13], trajectory=True)
    serial = SerialRunner().run(_policy(), jobs)
    with ProcessRunner(2) as runner:
        seen: list[int] = []
        parallel = runner.run(_policy(), jobs, lambda i, r: seen.append(i))
        again = runner.run(ScriptedPolicy("flip", 5.0), jobs[:1])  # a second batch on the same pool
    _same(serial, parallel)
    assert sorted(seen) == [0, 1, 2]
    assert [r.trial.seed for r in again] == [11]


class _DiesInAWorker(ScriptedPolicy):
    """The scripted flip operator, which kills its own process when that is not ``parent`` (the test's): a worker
    killed mid-episode (out of memory, a crash in native code)."""

    def __init__(self, parent: int) -> None:
        super().__init__("flip", 5.0)
        self.parent = parent

    def act(self, observation: Observation) -> np.ndarray:
        if os.getpid() != self.parent:
            os.kill(os.getpid(), signal.SIGKILL)
        return super().act(observation)


def _within(seconds: float, call: Callable[[], Any]) -> Any:
    """``call()``'s result or exception; a test failure (not a hung suite) when it takes longer than ``seconds``
    (the thread is left behind: it is a daemon)."""
    box: dict[str, Any] = {}

    def run() -> None:
        try:
            box["value"] = call()
        except BaseException as exc:  # re-raised in the test's thread
            box["error"] = exc

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    thread.join(seconds)
    if thread.is_alive():
        pytest.fail(f"still running after {seconds:g} s: the runner waits for a dead worker")
    if "error" in box:
        raise box["error"]
    return box["value"]


def test_a_worker_that_dies_stops_the_batch_with_one_line_and_the_pool_recovers() -> None:
    """multiprocessing.Pool replaces a dead worker and waits for its episode forever; the runner says so instead."""
    jobs = _jobs([31, 32, 33])
    assert len(SerialRunner().run(_DiesInAWorker(os.getpid()), jobs[:1])) == 1  # in this process it runs
    with ProcessRunner(2) as runner:
        start = time.monotonic()
        with pytest.raises(DimeError, match=r"rollout worker process died .* 0 of 3 episodes had finished") as err:
            _within(60.0, lambda: runner.run(_DiesInAWorker(os.getpid()), jobs))  # fails, not hangs, if it waits
        assert "\n" not in str(err.value) and time.monotonic() - start < 60
        again = _within(60.0, lambda: runner.run(_policy(), jobs[:2]))  # a new pool serves the next batch
    _same(SerialRunner().run(_policy(), jobs[:2]), again)


def test_make_runner_picks_serial_for_one_worker() -> None:
    assert isinstance(make_runner(1), SerialRunner)
    assert isinstance(make_runner(2), ProcessRunner)


def test_ray_returns_the_serial_results(local_ray: str) -> None:
    from dime_cli.learn.runner import RayRunner

    jobs = _jobs([21, 22])
    serial = SerialRunner().run(_policy(), jobs)
    with RayRunner(local_ray, workers=2) as runner:
        _same(serial, runner.run(_policy(), jobs))


def test_a_goal_judged_on_a_larger_goals_rollout_gets_its_own_rollouts_outcome() -> None:
    """Rotate by 15 degrees judged on the rollouts of rotate by 45: the outcomes of its own rollouts, trial for
    trial (successes, drops and timeouts), in this process and in workers."""
    short = {"time_limit": 4.0}
    small, large = {**short, "target_angle_deg": 15.0}, {**short, "target_angle_deg": 45.0}
    cfg = SimConfig(action_hz=5.0)
    policy = RandomPolicy("rotate", np.tile([-0.06, -0.06, 0.0], 4), np.tile([0.12, 0.06, 0.08], 4))
    seeds = range(8)
    own = SerialRunner().run(policy, [RolloutJob("rotate", s, small, cfg) for s in seeds])
    shared_jobs = [RolloutJob("rotate", s, large, cfg, also=(small,)) for s in seeds]
    with ProcessRunner(2) as runner:
        shared = runner.run(policy, shared_jobs)
    assert [r.also for r in shared] == [[r.trial] for r in own]
    outcomes = {r.trial.outcome for r in own}
    assert len(outcomes) >= 2, outcomes  # the comparison covers more than one way of ending
    assert all(s.trial.time >= o.trial.time for s, o in zip(shared, own, strict=True))


def test_a_goal_that_cannot_be_judged_on_the_rollout_is_refused() -> None:
    job = RolloutJob("rotate", 0, {"target_angle_deg": 45.0}, SimConfig(), also=({"target_angle_deg": 90.0},))
    with pytest.raises(ConfigError, match="cannot be judged on the rollouts of rotate"):
        SerialRunner().run(_policy_rotate(), [job])
    from dime_cli.rl.env import JointTargets

    fixed = RolloutJob("rotate", 0, {}, SimConfig(), space=JointTargets(steps=3), also=({"target_angle_deg": 45.0},))
    with pytest.raises(ConfigError, match="judged on Fingertips episodes only"):
        SerialRunner().run(_policy_rotate(), [fixed])


def _policy_rotate() -> RandomPolicy:
    return RandomPolicy("rotate", np.full(12, -0.02), np.full(12, 0.12))
