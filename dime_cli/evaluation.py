"""``dime eval``'s one public function: any policy ``--policy`` names, evaluated on seeded trials.

A policy is a file from ``dime train`` (an RL policy file runs in the environment it was trained in, everything
else in the task ``--task`` names), a baseline (hold, random, replay) or ``scripted``. RL policies need the
``learn`` extra; telling one from another file does not (the kind is read from the file), so a core install
evaluates the scripted operator, the baselines and the INN/BC files.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dime_cli.errors import DimeError
from dime_cli.learn.evaluate import VIDEO_SIZE, EvalResult, evaluate, make_policy
from dime_cli.learn.policy import read_npz
from dime_cli.learn.runner import Runner, TrialResult
from dime_cli.learn.scripted import gait_params
from dime_cli.rl import KIND as RL_KIND
from dime_cli.tasks import resolve_task


@dataclass
class EvalRequest:
    """What ``dime eval`` asks for; the fields are its options."""

    policy: str
    """A policy file, a baseline (hold, random, replay) or ``scripted``."""
    task: str | None = None
    """Task (or variant, e.g. rotate90) to run; None: rotate, or an RL policy's own."""
    trials: int = 50
    """Seeded episodes: reset seeds ``seed``, ``seed + 1``, ..."""
    seed: int = 0
    """Seed of the first trial."""
    episode: int = 0
    """replay: which demonstration's actions to replay."""
    data: Path | None = None
    """random/replay: the demonstrations that give the action box or the sequence (None: the bundled ones)."""
    action_hz: float | None = None
    """Rate at which the policy acts (None: 5 Hz as recorded, 30 Hz for the scripted operator)."""
    stream_hz: float = 30.0
    """Between two actions, targets stream linearly at this rate (0: each action is held)."""
    task_options: dict[str, Any] = field(default_factory=dict)
    """Task options on top of the variant's (e.g. ``time_limit``)."""
    privileged: bool = False
    """The policy observes the exact object position instead of the tracker's reports."""
    gait: dict[str, Any] = field(default_factory=dict)
    """scripted: parameters of the task's gait over its defaults (fields of its ``Gait`` class)."""
    sample: bool = False
    """RL policy files: act with draws from the policy's Gaussian (seeded by each trial's reset seed), as its
    training rollouts do, instead of its mean action."""
    video: Path | None = None
    """Film the first ``video_trials`` trials into this mp4 (None: no video)."""
    video_trials: int = 1
    """How many trials ``video`` films."""
    video_size: tuple[int, int] = VIDEO_SIZE
    """Width and height of the video frames."""

    @property
    def is_rl(self) -> bool:
        """Whether ``policy`` is an RL policy file (its kind, read from the file)."""
        return Path(self.policy).suffix == ".npz" and read_npz(Path(self.policy))[0]["kind"] == RL_KIND


def evaluate_request(
    request: EvalRequest,
    runner: Runner | None = None,
    progress: Callable[[int, TrialResult], None] | None = None,
) -> EvalResult:
    """Run ``request``'s trials on ``runner`` (default: this process); ``progress(i, trial)`` hears of each.
    Options an RL policy cannot take (its environment is fixed by training) are refused with one line."""
    r = request
    if r.is_rl:
        given = {
            "--option": bool(r.task_options),
            "--action-hz": r.action_hz is not None,
            "--privileged": r.privileged,
            "--data": r.data is not None,
            "--gait": bool(r.gait),
        }
        refused = [flag for flag, on in given.items() if on]
        if refused:
            trained = "which runs in the environment it was trained in"
            raise DimeError(f"{refused[0]}: {r.policy} is an RL policy, {trained}")
        from dime_cli.rl.evaluate import evaluate_rl

        result = evaluate_rl(
            r.policy,
            r.task,
            r.trials,
            r.seed,
            progress,
            runner=runner,
            video=r.video,
            video_trials=r.video_trials,
            video_size=r.video_size,
            sample=r.sample,
        )
        result.settings = {"policy": r.policy, **result.settings}
        return result
    if r.sample:
        raise DimeError(f"--sample: only an RL policy file draws its actions ({r.policy} is not one)")
    task, options = resolve_task(r.task or "rotate")
    policy, hz = make_policy(r.policy, task, r.episode, r.data, r.action_hz, r.gait)
    result = evaluate(
        policy,
        task,
        r.trials,
        r.seed,
        options | r.task_options,
        hz,
        r.video,
        r.video_trials,
        progress,
        r.stream_hz,
        privileged=r.privileged,
        runner=runner,
        video_size=r.video_size,
    )
    extra: dict[str, Any] = {"episode": r.episode} if r.policy == "replay" else {}
    if r.data is not None:
        extra["data"] = str(r.data)
    if r.gait:
        extra["gait"] = gait_params(task, r.gait)  # as the gait took them (30 -> 30.0)
    result.settings = {"policy": r.policy, **result.settings, **extra}
    return result
