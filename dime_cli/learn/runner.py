"""The one rollout runner: seeded episodes of a policy, in this process, in worker processes or on a Ray cluster.

``dime eval``, ``dime table`` and RL sampling (``dime train dapg|npg``, the evaluations of every RL method, ``dime
eval`` of an RL policy; :mod:`dime_cli.rl.sampler`) all hand a :class:`Runner` one policy and a batch of
:class:`RolloutJob` (task, task options, simulation config, seed) and get one :class:`RolloutResult` per job, **in
job order**. An episode depends only on its job (the reset, the tracker's noise and a baseline's draws are all seeded
by the job's seed; every policy is reset before each episode), so the three runners return identical results:

* :class:`SerialRunner`: every job in this process, one after the other;
* :class:`ProcessRunner`: a pool of ``workers`` processes on this machine (the default for more than one job);
* :class:`RayRunner`: Ray tasks on the cluster at ``address`` (``"local"`` starts a local Ray instance; the ``ray``
  extra).

What RL needs is part of the job and the result, not a second runner: the job's :class:`ActionSpace` says what
an action is and when the episode ends (:class:`Fingertips`, the default: the IK's fingertip targets until success,
a drop or the time limit; the RL environment's ``JointTargets``: joint goals for a fixed number of steps), and its
``noise_seed`` seeds a :class:`~dime_cli.learn.policy.StochasticPolicy`'s draws, so sampled actions depend on the
job alone too. With ``trajectory`` the result holds every step's state, joint angles, object quaternion, action,
log-probability, total reward and named reward terms.

Each process keeps one :class:`TaskSim` per (task, options, config), built on first use.
"""

from __future__ import annotations

import hashlib
import os
import pickle
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dime_cli.errors import ConfigError, DimeError
from dime_cli.learn.policy import Observation, Policy, StochasticPolicy
from dime_cli.learn.rollout import SimConfig, TaskSim
from dime_cli.tasks import Task, TaskStatus


class ActionSpace(ABC):
    """How a policy's action moves the hand, and when an episode of such actions ends."""

    @abstractmethod
    def apply(self, sim: TaskSim, action: np.ndarray) -> TaskStatus:
        """Run one action; the status after it, its ``success`` true if the task succeeded at any control period
        of the action."""

    @abstractmethod
    def ends(self, steps: int, status: TaskStatus) -> bool:
        """Whether the episode is over after ``steps`` actions, the last ending in ``status``."""


@dataclass(frozen=True)
class Fingertips(ActionSpace):
    """The paper's action: 4 fingertip targets (wrist frame, m) streamed to the IK over one action period
    (``TaskSim.step``); an episode ends at success, a drop or the task's time limit."""

    def apply(self, sim: TaskSim, action: np.ndarray) -> TaskStatus:
        return sim.step(np.asarray(action, dtype=np.float64).reshape(4, 3))

    def ends(self, steps: int, status: TaskStatus) -> bool:
        return status.done


@dataclass(frozen=True)
class RolloutJob:
    """One seeded episode to run."""

    task: str
    """Task name."""
    seed: int
    """Reset seed (the object's start, the tracker's noise, a random baseline's draws)."""
    options: dict[str, Any] = field(default_factory=dict)
    """Task options (config field names)."""
    sim: SimConfig = field(default_factory=SimConfig)
    """How the task is simulated (action rate, tracker or privileged, images)."""
    trajectory: bool = False
    """Also return every step's observation, action and reward (RL sampling)."""
    space: ActionSpace = field(default_factory=Fingertips)
    """What the policy's actions are and when the episode ends (RL: ``dime_cli.rl.env.JointTargets``)."""
    noise_seed: int | None = None
    """Seed of a :class:`StochasticPolicy`'s draws (RL sampling: a generator seeded by this job alone, so a draw
    does not depend on the runner); None: the policy's deterministic action (a Gaussian policy's mean)."""
    also: tuple[dict[str, Any], ...] = ()
    """Other goals judged on this same rollout: task options of goals the main one implies (``Task.implied_by``:
    Rotate 90 on a Rotate 180 rollout); each gets the outcome its own rollout would have had, in
    ``RolloutResult.also``. For episodes that end at success, a drop or the time limit (``Fingertips``), not for a
    fixed number of steps."""


@dataclass
class TrialResult:
    """How one episode ended (the ``episodes`` entries of ``dime eval --json``)."""

    seed: int
    """Reset seed."""
    outcome: str
    """success (at any action of the episode), dropped or timeout (how it ended otherwise)."""
    time: float
    """Seconds until the episode ended (s)."""
    angle_deg: float
    """The task's progress angle at the end (degrees)."""
    goal_deg: float | None = None
    """The progress angle this episode's task asked for (degrees): 180 on flip, the turn on rotate, the reset's drawn
    goal on spin (120 +- 30), so that a failed trial shows how far it was from its own goal (None in results
    written before the field)."""


@dataclass
class Trajectory:
    """Every step of one episode (with ``RolloutJob.trajectory``)."""

    states: np.ndarray
    """(T, 15) the observed states the policy acted on."""
    joints: np.ndarray
    """(T, 16) the measured joint angles it observed (rad)."""
    quaternions: np.ndarray
    """(T, 4) the object orientations it observed (w, x, y, z)."""
    goals: np.ndarray
    """(T, 16) the joint goal the controller held when it observed them (rad)."""
    actions: np.ndarray
    """(T, A) the actions it returned (fingertip targets, A = 12; joint targets, A = 16), as drawn (an action space
    clips them where it must)."""
    log_probs: np.ndarray | None
    """(T,) log pi(a | s) of each drawn action (jobs with a ``noise_seed``); None for deterministic actions."""
    rewards: np.ndarray
    """(T,) the task's total reward after each step."""
    terms: dict[str, np.ndarray]
    """Each named reward term (T,), ``total`` among them."""


@dataclass
class RolloutResult:
    """What one job produced."""

    trial: TrialResult
    """How the episode ended."""
    trajectory: Trajectory | None = None
    """Its steps, when the job asked for them."""
    also: list[TrialResult] = field(default_factory=list)
    """How the episode ended for each of the job's ``also`` goals, in their order."""


_SIMS: dict[str, TaskSim] = {}
"""This process's task scenes, by job key."""


def _sim_for(job: RolloutJob) -> TaskSim:
    key = repr((job.task, sorted(job.options.items()), job.sim))
    if key not in _SIMS:
        _SIMS[key] = TaskSim(job.task, job.options, job.sim)
    return _SIMS[key]


def _actor(policy: Policy, noise_seed: int | None) -> Callable[[Observation], tuple[np.ndarray, float]]:
    """(action, log-prob) of an observation: the policy's own action, or a draw seeded by the job."""
    if noise_seed is None:
        return lambda obs: (np.asarray(policy.act(obs), dtype=np.float64), np.nan)
    if not isinstance(policy, StochasticPolicy):
        raise ConfigError(
            f"a {policy.kind} policy acts deterministically: a job with a noise_seed needs a stochastic policy"
        )
    rng = np.random.default_rng(noise_seed)
    return lambda obs: policy.sample(obs, rng)


class _Judge:
    """Another goal judged on a rollout, every control period from the reset until its own episode would end."""

    def __init__(self, sim: TaskSim, options: dict[str, Any], seed: int) -> None:
        self.sim, self.task, self.seed = sim, sim.judge(options), seed
        self.task.reset_trackers(sim.data)
        self.trial: TrialResult | None = None

    def see(self, _state: object) -> None:
        if self.trial is None:
            status = self.task.status(self.sim.data)
            if status.done:
                self.trial = _trial(self.seed, status.success, status, self.task)

    def result(self) -> TrialResult:
        if self.trial is None:
            raise DimeError(f"{self.task.name}: the main goal ended before a goal it implies (a bug in implied_by)")
        return self.trial


def _trial(seed: int, succeeded: bool, status: TaskStatus, task: Task) -> TrialResult:
    outcome = "success" if succeeded else "dropped" if status.dropped else "timeout"
    angle, goal = (round(float(np.degrees(a)), 2) for a in (status.state.angle, task.target_angle()))
    return TrialResult(seed, outcome, round(status.time, 3), angle, goal)


def run_episode(sim: TaskSim, policy: Policy, job: RolloutJob) -> RolloutResult:
    """One seeded episode of ``policy`` in ``sim``, until the job's action space ends it (and the outcome of
    each of the job's ``also`` goals on it)."""
    if job.also and not isinstance(job.space, Fingertips):
        raise ConfigError("RolloutJob.also: other goals are judged on Fingertips episodes only (a fixed-length one "
                          "may end before a goal's own episode would)")  # fmt: skip
    obs = sim.reset(job.seed)
    judges = [_Judge(sim, options, job.seed) for options in job.also]
    for judge in judges:
        sim.state_hooks.append(judge.see)
    try:
        result = _episode(sim, policy, job, obs)
    finally:
        for judge in judges:
            sim.state_hooks.remove(judge.see)
    result.also = [judge.result() for judge in judges]
    return result


def _episode(sim: TaskSim, policy: Policy, job: RolloutJob, obs: Observation) -> RolloutResult:
    policy.reset()
    act = _actor(policy, job.noise_seed)
    seen: list[Observation] = []
    actions: list[np.ndarray] = []
    log_probs: list[float] = []
    terms: list[dict[str, float]] = []
    steps, succeeded = 0, False
    while True:
        action, log_prob = act(obs)
        status = job.space.apply(sim, action)
        steps += 1
        succeeded = succeeded or status.success
        if job.trajectory:
            seen.append(obs)
            actions.append(action.reshape(-1))
            log_probs.append(log_prob)
            terms.append(status.rewards)
        if job.space.ends(steps, status):
            break
        obs = sim.observe()
    assert sim.task is not None
    trial = _trial(job.seed, succeeded, status, sim.task)
    if not job.trajectory:
        return RolloutResult(trial)
    return RolloutResult(trial, _trajectory(seen, actions, log_probs if job.noise_seed is not None else None, terms))


def _trajectory(
    seen: list[Observation], actions: list[np.ndarray], log_probs: list[float] | None, terms: list[dict[str, float]]
) -> Trajectory:
    def rows(part: Callable[[Observation], np.ndarray | None]) -> np.ndarray:
        return np.stack([np.asarray(part(o), dtype=np.float64) for o in seen])

    return Trajectory(
        rows(lambda o: o.state),
        rows(lambda o: o.joints),
        rows(lambda o: o.object_quaternion),
        rows(lambda o: o.goal),
        np.stack(actions),
        None if log_probs is None else np.array(log_probs),
        np.array([t["total"] for t in terms]),
        {n: np.array([t[n] for t in terms]) for n in terms[0]},
    )


def run_job(policy: Policy, job: RolloutJob) -> RolloutResult:
    """Run one job in this process (what every runner calls, wherever it runs)."""
    return run_episode(_sim_for(job), policy, job)


class Runner(ABC):
    """Runs a batch of jobs of one policy; results come back in job order."""

    name: str

    @abstractmethod
    def run(
        self, policy: Policy, jobs: Sequence[RolloutJob], progress: Callable[[int, RolloutResult], None] | None = None
    ) -> list[RolloutResult]:
        """Run every job; ``progress(i, result)`` is called as each finishes (in any order)."""

    def close(self) -> None:  # noqa: B027  (a runner without workers has nothing to free)
        """Free the workers (a runner can be reused until then)."""

    def __enter__(self) -> Runner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class SerialRunner(Runner):
    """Every job in this process."""

    name = "serial"

    def run(
        self, policy: Policy, jobs: Sequence[RolloutJob], progress: Callable[[int, RolloutResult], None] | None = None
    ) -> list[RolloutResult]:
        out = []
        for i, job in enumerate(jobs):
            out.append(run_job(policy, job))
            if progress is not None:
                progress(i, out[-1])
        return out


_POLICIES: dict[str, Policy] = {}
"""Policies a worker has unpickled, by digest (a batch ships its policy once per job, unpickled once)."""


def _worker_job(payload: tuple[str, bytes, RolloutJob]) -> RolloutResult:
    digest, blob, job = payload
    if digest not in _POLICIES:
        _POLICIES.clear()
        _POLICIES[digest] = pickle.loads(blob)
    return run_job(_POLICIES[digest], job)


def _worker_init() -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's: it stops the pool
    os.environ.setdefault("MUJOCO_GL", "egl")
    # One core per worker (the workers are the parallelism), set before a torch policy's unpickling imports torch.
    for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[name] = "1"


def _pack(policy: Policy, jobs: Sequence[RolloutJob]) -> list[tuple[str, bytes, RolloutJob]]:
    blob = pickle.dumps(policy)
    digest = hashlib.sha256(blob).hexdigest()
    return [(digest, blob, job) for job in jobs]


class ProcessRunner(Runner):
    """A pool of worker processes on this machine (spawned, so no GL or thread state is inherited).

    A worker that dies before its episode ends (killed, out of memory, a crash in native code, or a script that
    starts a runner without an ``if __name__ == "__main__":`` guard, whose workers cannot start) stops the batch with
    one :class:`~dime_cli.errors.DimeError` line instead of waiting for it forever, as a plain
    ``multiprocessing.Pool`` would; the pool is built again on the next batch."""

    name = "process"

    def __init__(self, workers: int | None = None) -> None:
        self.workers = workers or os.cpu_count() or 1
        if self.workers < 1:
            raise ConfigError(f"--workers: expected at least 1, got {self.workers}")
        self._pool: Any = None

    def run(
        self, policy: Policy, jobs: Sequence[RolloutJob], progress: Callable[[int, RolloutResult], None] | None = None
    ) -> list[RolloutResult]:
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        if self._pool is None:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            self._pool = ProcessPoolExecutor(self.workers, mp.get_context("spawn"), initializer=_worker_init)
        out: list[RolloutResult | None] = [None] * len(jobs)
        pending = {self._pool.submit(_worker_job, item): i for i, item in enumerate(_pack(policy, jobs))}
        try:
            while pending:
                finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in finished:
                    i = pending.pop(future)
                    out[i] = future.result()
                    if progress is not None:
                        progress(i, out[i])  # type: ignore[arg-type]
        except BrokenProcessPool:
            self._stop()
            unfinished = sorted(job.seed for job, r in zip(jobs, out, strict=True) if r is None)
            raise DimeError(
                f"a rollout worker process died before its episode ended (killed, out of memory, a crash in native "
                f"code, or a script without an 'if __name__ == \"__main__\":' guard); {len(jobs) - len(unfinished)} of "
                f"{len(jobs)} episodes had finished, unfinished seeds {unfinished[0]}..{unfinished[-1]}"
            ) from None
        except BaseException:  # Ctrl-C or a failed job: stop the workers now, not after the queue
            self._stop()
            raise
        return [r for r in out if r is not None]

    def _stop(self) -> None:
        """Stop the workers now (the running episodes too) and forget the pool."""
        pool, self._pool = self._pool, None
        # The executor has no public way to stop a running job before Python 3.14's terminate_workers().
        for process in list((pool._processes or {}).values()):
            if process.is_alive():
                process.terminate()
        pool.shutdown(wait=True, cancel_futures=True)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None


class RayRunner(Runner):
    """Ray tasks on a cluster (``address``: ``host:port``, ``auto``, or ``local`` for a local instance)."""

    name = "ray"

    def __init__(self, address: str = "local", workers: int | None = None) -> None:
        try:
            import ray
        except ImportError:
            raise ConfigError("--ray-address needs Ray: pip install 'dime-cli[ray]'") from None
        self._ray = ray
        self._started = False
        if not ray.is_initialized():
            kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
            if address == "local":
                kwargs["num_cpus"] = workers or os.cpu_count() or 1
            else:
                kwargs["address"] = address
            ray.init(**kwargs)
            self._started = True
        self._remote = ray.remote(num_cpus=1)(_ray_job)

    def run(
        self, policy: Policy, jobs: Sequence[RolloutJob], progress: Callable[[int, RolloutResult], None] | None = None
    ) -> list[RolloutResult]:
        ray = self._ray
        ref = ray.put(pickle.dumps(policy))
        pending = {self._remote.remote(ref, job): i for i, job in enumerate(jobs)}
        out: list[RolloutResult | None] = [None] * len(jobs)
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            i = pending.pop(done[0])
            out[i] = ray.get(done[0])
            if progress is not None:
                progress(i, out[i])  # type: ignore[arg-type]
        return [r for r in out if r is not None]

    def close(self) -> None:
        if self._started:
            self._ray.shutdown()
            self._started = False


def _ray_job(blob: bytes, job: RolloutJob) -> RolloutResult:
    digest = hashlib.sha256(blob).hexdigest()
    return _worker_job((digest, blob, job))


RUNNERS = ("serial", "process", "ray")
"""Runner names."""


def make_runner(workers: int | None = None, ray_address: str | None = None) -> Runner:
    """The runner for these options: Ray if an address is given, else worker processes (serial for one worker)."""
    if ray_address:
        return RayRunner(ray_address, workers)
    if workers is not None and workers < 1:
        raise DimeError(f"--workers: expected at least 1, got {workers}")
    n = workers or os.cpu_count() or 1
    return SerialRunner() if n == 1 else ProcessRunner(n)
