"""``dime eval`` for RL policies: seeded trials of an ``rl`` policy file in the environment it was trained in, and
the hold and random baselines in the same environment."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from dime_cli.errors import DimeError
from dime_cli.learn.evaluate import VIDEO_SIZE, EvalResult, TrialResult, run_trials
from dime_cli.learn.runner import Runner
from dime_cli.rl.arrays import GaussianPolicy
from dime_cli.rl.env import ACTION_DIM, OBS_DIM, RLEnvConfig


def baseline_arrays(name: str, obs_dim: int = OBS_DIM) -> dict[str, np.ndarray]:
    """A trivial policy as Gaussian arrays: ``hold`` (the zero action: the start posture) or ``random`` (zero mean,
    standard deviation 1 on the [-1, 1] joint box: random postures)."""
    if name not in ("hold", "random"):
        raise DimeError(f"unknown baseline '{name}' (baselines: hold, random)")
    w = np.zeros((ACTION_DIM, obs_dim))
    return {
        "w0": w,
        "b0": np.zeros(ACTION_DIM),
        "log_std": np.zeros(ACTION_DIM) if name == "random" else np.full(ACTION_DIM, -30.0),
    }


def evaluate_rl(
    policy: Path | str,
    task: str | None,
    trials: int,
    seed: int = 0,
    progress: Callable[[int, TrialResult], None] | None = None,
    env_overrides: dict[str, Any] | None = None,
    runner: Runner | None = None,
    video: Path | None = None,
    video_trials: int = 1,
    video_size: tuple[int, int] = VIDEO_SIZE,
    sample: bool = False,
) -> EvalResult:
    """Run ``trials`` episodes (reset seeds seed, seed+1, ...) of an RL policy file, acting with the policy's mean
    (``sample``: with draws from its Gaussian, the generator seeded by the trial's reset seed, as the random
    baseline draws), or of the baseline ``hold`` or ``random`` (then ``task`` names the task), on ``runner``
    (default: this process; every runner gives the same trials). ``video``: the first ``video_trials`` run in
    this process, filmed (the same trials as unfilmed)."""
    if trials < 1:
        raise DimeError(f"--trials: expected at least 1, got {trials}")
    if str(policy) in ("hold", "random"):
        if task is None:
            raise DimeError(f"--task: the {policy} baseline needs a task")
        env_cfg, arrays, kind = RLEnvConfig(task=task), None, str(policy)
        sampled = kind == "random"
    else:
        loaded = GaussianPolicy.load(Path(policy))
        config, arrays = loaded.config, loaded.arrays
        env_cfg, kind, sampled = RLEnvConfig(**config["env"]), f"rl:{config.get('method', '?')}", sample
        if task is not None and task != env_cfg.task:
            raise DimeError(f"{policy}: this policy was trained for task '{env_cfg.task}', not '{task}'")
    for k, v in (env_overrides or {}).items():
        setattr(env_cfg, k, v)
    if arrays is None:  # a baseline, as wide as its environment's observation
        arrays = baseline_arrays(kind, env_cfg.obs_dim)
    jobs = [env_cfg.job(seed + i, seed + i if sampled else None) for i in range(trials)]
    settings = {
        "seed": seed,
        "action_hz": env_cfg.action_hz,
        "horizon_s": env_cfg.horizon,
        "turn": env_cfg.turn,
        "action": env_cfg.action,
        "sampled": sampled,
    }
    result = EvalResult(env_cfg.task, dict(env_cfg.task_options), kind, settings=settings)
    pol = GaussianPolicy.in_env(env_cfg, arrays)
    runs, result.interrupted = run_trials(pol, jobs, runner, progress, video, video_trials, video_size)
    result.trials.extend(r.trial for r in runs)
    return result
