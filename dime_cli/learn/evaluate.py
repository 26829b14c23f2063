"""Evaluate a policy in MuJoCo: seeded trials of a task, success rate with a 95% Wilson interval, time to success.

Trial ``i`` resets the task with seed ``seed + i``, so two policies evaluated with the same seed face the same
initial object poses. A visual policy gets the robot image rendered as ``dime record`` renders it (``side``
camera, the size its demonstrations had).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dime_cli import interrupts
from dime_cli.errors import ConfigError, DimeError
from dime_cli.learn.policy import Policy
from dime_cli.learn.rollout import SimConfig, TaskSim
from dime_cli.learn.runner import RolloutJob, RolloutResult, Runner, SerialRunner, TrialResult, run_episode
from dime_cli.rates import CONTROL_HZ

VIDEO_SIZE = (480, 360)
"""Width and height of ``--video`` frames: the ``side`` camera at 4:3 shows the whole hand, thumb included."""
VIDEO_FPS = 30.0
"""Frames per simulated second of ``--video``: the camera rate, whatever the policy's action rate."""
VIDEO_AFTER_S = 0.6
"""A filmed trial goes on this long past its outcome (the hand holding where it is), so the video shows what
followed; the trial's result is taken at the outcome, as for unfilmed trials."""


def wilson_interval(successes: int, trials: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (95% by default)."""
    if trials <= 0:
        return 0.0, 1.0
    p = successes / trials
    denom = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


@dataclass
class EvalResult:
    """Success statistics of a policy on a task."""

    task: str
    """Task name."""
    task_options: dict[str, Any]
    """Options the task was made with."""
    policy: str
    """Policy kind."""
    trials: list[TrialResult] = field(default_factory=list)
    """Every trial."""
    interrupted: bool = False
    """Ctrl-C ended the evaluation: ``trials`` holds the trials completed before it (the one running is dropped)."""
    also: list[EvalResult] = field(default_factory=list)
    """The same trials judged by each of ``evaluate``'s ``also`` goals (their own task options), in their order."""
    settings: dict[str, Any] = field(default_factory=dict)
    """How the trials ran, so that a saved result says how to rerun it: the first seed, the action and streaming
    rates, the observation model; ``dime eval`` adds the policy as named and the gait given."""

    @property
    def successes(self) -> int:
        """Number of successful trials."""
        return sum(t.outcome == "success" for t in self.trials)

    @property
    def success_rate(self) -> float:
        """Fraction of successful trials."""
        return self.successes / len(self.trials) if self.trials else 0.0

    @property
    def interval(self) -> tuple[float, float]:
        """95% Wilson interval of the success rate."""
        return wilson_interval(self.successes, len(self.trials))

    @property
    def mean_time_to_success(self) -> float | None:
        """Mean seconds to success over the successful trials (None when none succeeded)."""
        times = [t.time for t in self.trials if t.outcome == "success"]
        return float(np.mean(times)) if times else None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (``dime eval --json``)."""
        lo, hi = self.interval
        return {
            "task": self.task,
            "task_options": self.task_options,
            "policy": self.policy,
            "trials": len(self.trials),
            "successes": self.successes,
            "success_rate": self.success_rate,
            "wilson95": [lo, hi],
            "mean_time_to_success_s": self.mean_time_to_success,
            "episodes": [asdict(t) for t in self.trials],
            "interrupted": self.interrupted,
            "settings": self.settings,
        }


def make_policy(
    spec: str,
    task: str,
    episode: int = 0,
    data: Path | None = None,
    action_hz: float | None = None,
    gait: dict[str, Any] | None = None,
) -> tuple[Policy, float]:
    """The policy ``dime eval --policy SPEC`` names (a file, a baseline or ``scripted``) and the rate it acts at
    (``action_hz``, default 5 Hz as recorded, 30 Hz for the scripted operator). ``gait``: parameters of the scripted
    operator's gait (only with ``scripted``)."""
    from dime_cli.learn.baselines import BASELINES, baseline_policy
    from dime_cli.learn.policy import load_policy
    from dime_cli.learn.scripted import ScriptedPolicy

    hz = action_hz or (30.0 if spec == "scripted" else 5.0)
    if spec == "scripted":
        return ScriptedPolicy(task, hz, gait), hz
    if gait:
        raise ConfigError(f"--gait: only the scripted operator has a gait, not --policy {spec}")
    if spec in BASELINES:
        return baseline_policy(spec, task, data, episode), hz
    return load_policy(Path(spec)), hz


def evaluate(
    policy: Policy,
    task: str,
    trials: int = 50,
    seed: int = 0,
    options: dict[str, Any] | None = None,
    action_hz: float = 5.0,
    video: Path | None = None,
    video_trials: int = 1,
    progress: Callable[[int, TrialResult], None] | None = None,
    stream_hz: float = 30.0,
    ramp: float = 1.0,
    privileged: bool = False,
    runner: Runner | None = None,
    video_size: tuple[int, int] = VIDEO_SIZE,
    also: Sequence[dict[str, Any]] = (),
) -> EvalResult:
    """Run ``trials`` seeded episodes of ``policy`` on ``task``; ``video`` records the first ``video_trials``
    (``video_size`` frames at the camera rate).

    ``also``: task options of other goals judged on the same episodes (goals the main one implies, as Rotate 90
    on Rotate 180's episodes: ``Task.implied_by``); their results, the same as their own evaluation would give,
    are in ``EvalResult.also``.

    ``stream_hz``: targets between two actions stream linearly at this rate (0 holds each action).
    ``privileged``: the policy observes the exact object position instead of the tracker's reports.
    ``runner``: where the episodes run (default: in this process); the results are the same on every runner.
    """
    if trials < 1:
        raise DimeError(f"--trials: expected at least 1, got {trials}")
    config = SimConfig(
        action_hz=action_hz,
        image_size=policy.image_size,
        image_quality=policy.image_quality,
        stream_hz=stream_hz,
        ramp=ramp,
        privileged=privileged,
    )
    sim = TaskSim(task, options, config)
    goals = tuple(dict(g) for g in also)
    settings = {"seed": seed, "action_hz": action_hz, "stream_hz": stream_hz, "privileged": privileged}
    result = EvalResult(task, dict(options or {}), policy.kind, settings=settings)
    result.also = [EvalResult(task, dict(g), policy.kind, settings=settings) for g in goals]
    jobs = [RolloutJob(task, seed + i, dict(options or {}), config, also=goals) for i in range(trials)]
    runs: list[RolloutResult] = []
    interrupted = True
    try:
        policy.check(sim.reset(seed))  # refuse a policy of another task before running anything
        for g in goals:
            sim.judge(g)  # and a goal that cannot be judged on these episodes
        runs, interrupted = run_trials(policy, jobs, runner, progress, video, video_trials, video_size, sim)
    except KeyboardInterrupt:  # during the check, before the first trial
        interrupts.note()
    finally:
        sim.close()
    for r in runs:
        result.trials.append(r.trial)
        for judged, trial in zip(result.also, r.also, strict=True):
            judged.trials.append(trial)
    for r in (result, *result.also):
        r.interrupted = interrupted  # what was kept is the caller's to say (a table drops the cell that was running)
    return result


def run_trials(
    policy: Policy,
    jobs: Sequence[RolloutJob],
    runner: Runner | None = None,
    progress: Callable[[int, TrialResult], None] | None = None,
    video: Path | None = None,
    video_trials: int = 1,
    video_size: tuple[int, int] = VIDEO_SIZE,
    sim: TaskSim | None = None,
) -> tuple[list[RolloutResult], bool]:
    """Run ``jobs`` of ``policy``: with ``video``, the first ``video_trials`` filmed in this process (in ``sim``, or
    in a sim made for the jobs), the rest on ``runner`` (default: this process); ``progress(i, trial)`` hears of
    each as it ends, ``i`` counting the finished ones. Returns the results in job order and whether Ctrl-C stopped
    the run (then the finished ones only: the one running is dropped)."""
    n_filmed = min(video_trials, len(jobs)) if video is not None else 0
    done: dict[int, RolloutResult] = {}

    def filmed(i: int, r: RolloutResult) -> None:
        done[i] = r
        if progress is not None:
            progress(i, r.trial)

    def ran(i: int, r: RolloutResult) -> None:  # jobs finish in any order: report how many have
        done[n_filmed + i] = r
        if progress is not None:
            progress(len(done) - 1, r.trial)

    interrupted = False
    try:
        if video is not None and n_filmed:
            film_sim = sim or TaskSim(jobs[0].task, jobs[0].options, jobs[0].sim)
            try:
                film_trials(film_sim, policy, jobs[:n_filmed], video, video_size, filmed)
            finally:
                if film_sim is not sim:
                    film_sim.close()
        (runner or SerialRunner()).run(policy, jobs[n_filmed:], ran)
    except KeyboardInterrupt:
        interrupted = True
        interrupts.note()
    return [done[i] for i in sorted(done)], interrupted


def film_trials(
    sim: TaskSim,
    policy: Policy,
    jobs: Sequence[RolloutJob],
    video: Path,
    size: tuple[int, int] = VIDEO_SIZE,
    done: Callable[[int, RolloutResult], None] | None = None,
) -> list[RolloutResult]:
    """Run ``jobs`` in ``sim`` (this process), filmed one after another at the camera rate into ``video``; each
    goes on ``VIDEO_AFTER_S`` past its outcome with the hand holding its last goal (for the video only), and
    ``done(i, result)`` hears of it. Ctrl-C keeps the video of what ran (and what ``done`` kept)."""
    from dime_cli.render import SceneVideo

    film = _Film(sim, SceneVideo(sim.model, video, VIDEO_FPS, size, camera="side", compose=_caption))
    sim.state_hooks.append(film.on_state)
    results: list[RolloutResult] = []
    ok = False
    try:
        for i, job in enumerate(jobs):
            film.start(f"{sim.task_name} seed {job.seed}")
            r = run_episode(sim, policy, job)
            results.append(r)
            film.caption = f"{sim.task_name} seed {job.seed}  {r.trial.outcome.upper()} at {r.trial.time:.2f} s"
            for _ in range(max(1, round(VIDEO_AFTER_S * CONTROL_HZ))):
                sim.step()  # one control period, the goals as the episode left them
            if done is not None:
                done(i, r)
        ok = True
    except KeyboardInterrupt:
        ok = True
        raise
    finally:
        sim.state_hooks.remove(film.on_state)
        film.video.close(ok)
    return results


class _Film:
    """Adds a frame of the simulation to the video every camera period (a state hook at the control rate)."""

    def __init__(self, sim: TaskSim, video: Any) -> None:
        self.sim, self.video = sim, video
        self.every = max(1, round(1.0 / (VIDEO_FPS * sim.backend.period)))
        self.steps = 0
        self.caption = ""
        self.t0 = 0.0

    def start(self, caption: str) -> None:
        """A new trial begins (its reset comes next: time 0 is read at the first step)."""
        self.steps, self.caption, self.t0 = 0, caption, -1.0

    def on_state(self, state: object) -> None:
        if self.t0 < 0:
            self.t0 = float(self.sim.data.time) - self.sim.backend.period
        if self.steps % self.every == 0:
            self.video.add(self.sim.data, payload=f"{self.caption}  t {self.sim.data.time - self.t0:.2f} s")
        self.steps += 1


def _caption(rgb: np.ndarray, text: object) -> np.ndarray:
    from dime_cli.render import draw_label

    return draw_label(rgb, str(text), "bottom-left")
