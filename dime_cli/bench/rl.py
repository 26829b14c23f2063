"""``dime bench rl``: the cost of a learners' environment step against raw ``mj_step`` of the same scene, the same
for the fingertip environment (IK at 30 Hz, 5 Hz actions) it replaces, and the throughput of RL sampling on the
rollout runner with 1, 2 and 4 worker processes as a ratio to one.

The raw baseline replays the physics states the environment went through: each recorded state is restored
(``mj_setState``, full physics) and stepped as the backend steps it (``substeps`` mj_steps per control period), so
both numbers cover exactly the same contacts.
"""

from __future__ import annotations

import os
import time

import mujoco
import numpy as np

from dime_cli.bench.report import BenchReport
from dime_cli.rates import steps_per
from dime_cli.rl.env import RLEnvConfig

SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS


def _raw_per_period(model: mujoco.MjModel, states: list[np.ndarray], ctrls: list[np.ndarray], substeps: int) -> float:
    data = mujoco.MjData(model)
    start = time.perf_counter()
    for s, c in zip(states, ctrls, strict=True):
        mujoco.mj_setState(model, data, s, SPEC)
        data.ctrl[:] = c
        mujoco.mj_step(model, data, nstep=substeps)
    return (time.perf_counter() - start) / len(states)


def _record(model: mujoco.MjModel, data: mujoco.MjData, states: list, ctrls: list) -> None:
    s = np.empty(mujoco.mj_stateSize(model, SPEC))
    mujoco.mj_getState(model, data, s, SPEC)
    states.append(s)
    ctrls.append(data.ctrl.copy())


def _joint_env(task: str, steps: int, rng: np.random.Generator) -> tuple[float, float, int]:
    """(seconds per env step, raw seconds per control period, control periods per step)."""
    from dime_cli.rl.env import JointTargetEnv, RLEnvConfig

    env = JointTargetEnv(RLEnvConfig(task=task))
    env.reset(seed=0)
    actions = np.clip(0.3 * rng.standard_normal((steps, 16)), -1, 1)
    t = time.perf_counter()
    for i in range(steps):
        _, _, _, trunc, _ = env.step(actions[i])
        if trunc:
            env.reset(seed=i)
    per_step = (time.perf_counter() - t) / steps
    # The raw replay: record the states of the same kind of steps.
    states: list = []
    ctrls: list = []
    env.reset(seed=0)
    sim = env.sim
    for i in range(min(steps, 20)):
        sim.set_joint_targets(env.goal_from_action(actions[i]))
        for _ in range(env.period_steps):
            _record(sim.model, sim.data, states, ctrls)
            sim.step()
    raw = _raw_per_period(sim.model, states, ctrls, sim.scene.substeps)
    env.close()
    return per_step, raw, env.period_steps


def _tip_env(task: str, steps: int, rng: np.random.Generator) -> tuple[float, float, int, float]:
    """The fingertip environment (dime_cli.learn.env): (s per step, raw s per period, periods per step, IK share)."""
    from dime_cli.learn.env import DimeTaskEnv, action_from_targets

    env = DimeTaskEnv(task, action_hz=5.0)
    periods = steps_per(5.0)
    env.reset(seed=0)
    home = action_from_targets(env.sim.fingertips())
    ik = env.sim.controller.ik
    solve, spent = ik.solve, [0.0]

    def timed(*a, **k):  # type: ignore[no-untyped-def]
        t0 = time.perf_counter()
        try:
            return solve(*a, **k)
        finally:
            spent[0] += time.perf_counter() - t0

    ik.solve = timed  # type: ignore[method-assign]
    t = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(np.clip(home + 0.05 * rng.standard_normal(12), -1, 1))
        if term or trunc:
            env.reset(seed=1)
    total = time.perf_counter() - t
    ik.solve = solve  # type: ignore[method-assign]
    per_step = total / steps
    states: list = []
    ctrls: list = []
    sim = env.sim
    sim.reset(0)
    for _ in range(periods * 4):
        _record(sim.model, sim.data, states, ctrls)
        sim.step()
    raw = _raw_per_period(sim.model, states, ctrls, sim.scene.substeps)
    env.close()
    return per_step, raw, periods, spent[0] / total


def _throughput(task: str, workers: int, episodes: int) -> float:
    """Episodes per second of RL sampling on the rollout runner with ``workers`` processes (1: serial), start-up
    excluded."""
    from dime_cli.learn.runner import make_runner
    from dime_cli.rl.env import RLEnvConfig
    from dime_cli.rl.evaluate import baseline_arrays
    from dime_cli.rl.sampler import sample

    env = RLEnvConfig(task=task)
    arrays = baseline_arrays("random")
    with make_runner(workers) as runner:
        sample(runner, env, arrays, [env.job(i, i) for i in range(workers)])  # warm every worker
        t = time.perf_counter()
        sample(runner, env, arrays, [env.job(100 + i, i) for i in range(episodes)])
        return episodes / (time.perf_counter() - t)


def run(quick: bool = False, task: str = "flip") -> BenchReport:
    """Measure the step costs and the sampler throughput (``quick``: fewer steps and episodes)."""
    report = BenchReport("rl", "Reinforcement learning: environment step cost, sampler throughput")
    rng = np.random.default_rng(0)
    steps = 6 if quick else 200
    per_step, raw, periods = _joint_env(task, steps, rng)
    raw_step = raw * periods
    report.add(
        f"{task} joint-target env step (10 Hz, {periods} control periods)",
        per_step * 1e3,
        "ms",
        baseline=f"raw mj_step of the same states ({periods} x substeps)",
        ratio=per_step / raw_step,
    )
    tip_step, tip_raw, tip_periods, ik_share = _tip_env(task, 3 if quick else 50, rng)
    report.add(
        f"{task} fingertip env step (5 Hz, IK at 30 Hz, {tip_periods} control periods)",
        tip_step * 1e3,
        "ms",
        baseline=f"raw mj_step of the same states ({tip_periods} x substeps)",
        ratio=tip_step / (tip_raw * tip_periods),
    )
    report.add("share of the fingertip env step spent in IK", 100 * ik_share, "%")
    report.add(
        "joint-target env: cost per simulated second",
        per_step * (300.0 / periods) * 1e3,
        "ms",
        baseline="fingertip env, same",
        ratio=(per_step / periods) / (tip_step / tip_periods),
    )
    episodes = 2 if quick else 16
    one = _throughput(task, 1, episodes)
    report.add("sampler, 1 worker (serial)", one, "episodes/s")
    if quick:  # starting worker processes is most of a quick run; tests/test_rl_sampler.py covers them
        report.notes.append("--quick: the worker-process rows are skipped")
    for n in () if quick else (2, 4):
        rate = _throughput(task, n, episodes)
        report.add(f"sampler, {n} worker processes", rate, "episodes/s", baseline="1 worker", ratio=rate / one)
    report.notes.append(
        f"{os.cpu_count()} CPU cores, shared with other work while measured; episodes of {task} are "
        f"{RLEnvConfig(task=task).steps} steps. Ratios, not absolute times, are the figures."
    )
    return report
