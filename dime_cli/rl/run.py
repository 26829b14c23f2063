"""Training runs: one folder per run, one subfolder per seed with ``progress.csv``, ``checkpoint.pt`` and
``policy.npz``; ``--resume`` continues each seed from its checkpoint and gives the same numbers as a run that was
never stopped (the CSV's wall-clock column aside).

Layout of ``RUN/``: ``config.json`` (method, environment, algorithm config, budget); ``seed_<s>/progress.csv``
(one row per iteration: environment steps, episodes, training return and success, evaluation success and return
on the held-out seeds, wall time, the mean per-episode sum of each named reward term); ``seed_<s>/checkpoint.pt``
(everything needed to continue, written atomically after every iteration); ``seed_<s>/policy.npz`` (the latest
policy, for ``dime eval``).
"""

from __future__ import annotations

import csv
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from dime_cli.errors import ConfigError, DimeError
from dime_cli.fields import config_options
from dime_cli.learn.runner import Runner
from dime_cli.registry import Registry
from dime_cli.rl.env import RLEnvConfig, stored_env
from dime_cli.rl.methods import METHODS
from dime_cli.rl.sampler import evaluation_jobs, sample
from dime_cli.tasks import resolve_task

IMPLEMENTATIONS = ("dime_cli.rl.dapg_run", "dime_cli.rl.ppo")
"""The modules that register the RL methods' trainers and configs (imported when a method is looked up)."""
TRAINERS: Registry[Callable[..., Path]] = Registry("RL method", IMPLEMENTATIONS)
"""Method name -> the function that trains one seed: (config, seed, folder, resume, progress) -> policy file;
each registers itself beside its implementation."""
ALGO_CONFIGS: Registry[type] = Registry("RL method", IMPLEMENTATIONS)
"""Method name -> the dataclass its ``--option`` fields belong to (PPOConfig, DAPGConfig), registered beside the
trainer."""
CSV_FIELDS = [
    "iteration",
    "env_steps",
    "episodes",
    "train_return",
    "train_success",
    "eval_success",
    "eval_return",
    "wall_time_s",
]
"""The fixed columns of ``progress.csv``; ``reward_<term>`` columns follow."""
DEFAULT_STEPS = 20000
"""Environment steps per seed of a new run when ``--steps`` is not given."""


@dataclass
class RunConfig:
    """One ``dime train`` RL run."""

    method: str
    """ppo, bcrl, dapg or npg."""
    env: RLEnvConfig
    """The learners' environment."""
    steps: int
    """Environment steps per seed (training rollouts; evaluation steps are not counted)."""
    seeds: list[int]
    """Run seeds; each seed is an independent run."""
    data: str | None = None
    """Folder of demonstration episodes (bcrl, dapg); None: the bundled scripted ones."""
    demos: int | None = None
    """Use only the first N successful demonstrations (bcrl, dapg); None: all."""
    workers: int = 1
    """Worker processes of the rollout runner on this machine (1: sample in this process; PPO / BCRL: also their
    SubprocVecEnv processes)."""
    ray_address: str | None = None
    """Sample on the rollout runner's Ray tasks at this address ('local': start Ray here; dapg and npg)."""
    eval_every: int = 1
    """Evaluate on the held-out seeds every this many iterations."""
    eval_episodes: int = 10
    """Held-out evaluation episodes (reset seeds 0 .. n-1, those of ``dime eval --seed 0``)."""
    algo: dict[str, Any] = field(default_factory=dict)
    """Fields of the method's config (DAPGConfig or PPOConfig)."""

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ConfigError(f"unknown RL method '{self.method}' (methods: {', '.join(METHODS)})")
        if self.steps < 1 or not self.seeds or self.eval_every < 1 or self.eval_episodes < 1:
            raise ConfigError("--steps, --seeds, eval_every and eval_episodes must be positive")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields."""
        return {**asdict(self), "env": asdict(self.env)}


Progress = Callable[[int, int, dict[str, Any]], None]
"""Called after each iteration with (seed, environment steps so far, the CSV row)."""


def parse_seeds(text: str) -> list[int]:
    """'0-9' or '0,3,5' or '2' -> a list of seeds."""
    out: list[int] = []
    try:
        for part in text.split(","):
            a, sep, b = part.strip().partition("-")
            out.extend(range(int(a), int(b) + 1) if sep else [int(a)])
    except ValueError:
        raise ConfigError(f"--seeds: expected N, A-B or a comma list, got '{text}'") from None
    if not out or min(out) < 0:
        raise ConfigError(f"--seeds: expected non-negative seeds, got '{text}'")
    return out


class CsvLog:
    """``progress.csv`` of one seed; on resume, rows past the checkpoint's iteration are dropped."""

    def __init__(self, path: Path, terms: list[str], keep_through: int | None) -> None:
        self.path = path
        self.fields = CSV_FIELDS + [f"reward_{t}" for t in terms]
        rows: list[dict[str, str]] = []
        if keep_through is not None and path.is_file():
            with open(path, newline="") as fh:
                rows = [r for r in csv.DictReader(fh) if int(r["iteration"]) <= keep_through]
        with open(path, "w", newline="") as fh:
            w = csv.DictWriter(fh, self.fields)
            w.writeheader()
            w.writerows(rows)

    def append(self, row: dict[str, Any]) -> None:
        """Write one row and flush it to disk."""
        with open(self.path, "a", newline="") as fh:
            csv.DictWriter(fh, self.fields, extrasaction="ignore").writerow(row)


def summarize(episodes: list[dict[str, Any]]) -> dict[str, float]:
    """Mean return, success rate and mean per-term sums of a batch of episodes."""
    out = {
        "return": float(np.mean([e["rewards"].sum() for e in episodes])),
        "success": float(np.mean([e["success"] for e in episodes])),
    }
    for term in episodes[0]["terms"]:
        out[f"reward_{term}"] = float(np.mean([e["terms"][term] for e in episodes]))
    return out


def evaluate_arrays(runner: Runner, env: RLEnvConfig, arrays: dict[str, np.ndarray], n: int) -> dict[str, float]:
    """:func:`summarize` of mean-action episodes on the held-out reset seeds 0 .. n-1, on the rollout runner."""
    return summarize(sample(runner, env, arrays, evaluation_jobs(env, n)))


def open_log(
    folder: Path, runner: Runner, config: RunConfig, arrays: dict[str, np.ndarray], resumed_at: int | None
) -> tuple[CsvLog, list[str]]:
    """A seed's ``progress.csv`` and its reward-term names (read off one evaluation episode); a new run (no
    ``resumed_at`` iteration) gets row 0: the starting policy ``arrays`` evaluated before any RL step."""
    probe = evaluate_arrays(runner, config.env, arrays, 1)
    terms = [t[len("reward_") :] for t in probe if t.startswith("reward_")]
    log = CsvLog(folder / "progress.csv", terms, resumed_at)
    if resumed_at is None:
        start = evaluate_arrays(runner, config.env, arrays, config.eval_episodes)
        log.append(progress_row(0, 0, 0, None, start, 0.0, terms))
    return log, terms


def save_checkpoint(path: Path, state: dict[str, Any]) -> None:
    """Write a checkpoint atomically (torch.save of plain tensors, arrays and numbers)."""
    from dime_cli.learn.nets import torch

    tmp = path.with_name(path.name + ".tmp")
    torch.save(state, tmp)
    tmp.replace(path)


def load_checkpoint(path: Path) -> dict[str, Any]:
    """Read a checkpoint written by :func:`save_checkpoint`."""
    from dime_cli.learn.nets import torch

    try:
        return torch.load(path, weights_only=False)
    except Exception as exc:  # noqa: BLE001  (any unreadable file is the same one-line error)
        raise DimeError(f"{path}: not a readable checkpoint ({type(exc).__name__})") from None


def _stored_config(out: Path) -> dict[str, Any]:
    """A run folder's config.json, with the environment fields added since it was written at their defaults
    (which is what the run used)."""
    cfg_path = out / "config.json"
    if not cfg_path.is_file():
        raise DimeError(f"{out}: no run to resume (no config.json)")
    try:
        old = json.loads(cfg_path.read_text())
    except (OSError, ValueError) as exc:
        raise DimeError(f"{cfg_path}: not a readable run config ({type(exc).__name__})") from None
    if not isinstance(old, dict) or not isinstance(old.get("env"), dict) or "method" not in old:
        raise DimeError(f"{cfg_path}: not a run config (expected an object with 'method' and 'env')")
    old["env"] = stored_env(old["env"])
    return old


def read_run_config(out: Path) -> RunConfig:
    """The :class:`RunConfig` a run folder was last trained with (``config.json``)."""
    old = _stored_config(Path(out))
    known = {f.name for f in fields(RunConfig)}
    env_known = {f.name for f in fields(RLEnvConfig)}
    env = RLEnvConfig(**{k: v for k, v in old["env"].items() if k in env_known})
    return RunConfig(**{**{k: v for k, v in old.items() if k in known}, "env": env})


ENV_FLAGS = {"action_hz": "--action-hz", "horizon_s": "--horizon", "turn": "--turn", "action": "--action"}
"""The ``dime train`` flag of each environment setting it takes."""


def run_config(
    method: str,
    out: Path,
    resume: bool,
    *,
    task: str | None = None,
    steps: int | None = None,
    seeds: str | None = None,
    data: str | None = None,
    demos: int | None = None,
    workers: int = 1,
    ray_address: str | None = None,
    action_hz: float | None = None,
    horizon_s: float | None = None,
    turn: bool | None = None,
    action: str | None = None,
    eval_every: int | None = None,
    eval_episodes: int | None = None,
    algo: dict[str, Any] | None = None,
) -> RunConfig:
    """The run ``dime train METHOD`` asks for. A new run takes the defaults for what is not given (``task`` is
    required); ``resume`` takes the run's own settings for them, so ``dime train dapg --out RUN --resume`` finishes an
    interrupted run, and ``--steps N`` extends it. A given setting that differs from the run's is refused by
    :func:`prepare_run`, except the budget (``steps``, added ``seeds``) and the sampler (``workers``,
    ``ray_address``)."""
    base = read_run_config(Path(out)) if resume else None
    if task is not None:
        name, task_options = resolve_task(task)
        env_task: dict[str, Any] = {"task": name, "task_options": dict(task_options)}
    elif base is not None:
        env_task = {"task": base.env.task, "task_options": dict(base.env.task_options)}
    else:
        raise DimeError(f"--task: '{method}' trains on a task: give --task flip, spin or rotate")
    if method == "ppo" and data is not None:
        raise DimeError("--data: ppo learns from scratch and reads no demonstrations (bcrl and dapg do)")
    start = base if base is not None else RunConfig(method, RLEnvConfig(**env_task), steps=DEFAULT_STEPS, seeds=[0])
    given = {"action_hz": action_hz, "horizon_s": horizon_s, "turn": turn, "action": action}
    try:
        env = replace(start.env, **env_task, **{k: v for k, v in given.items() if v is not None})
    except ConfigError as exc:  # name the flag the user typed, not the config field behind it
        name, _, rest = str(exc).partition(":")
        if given.get(name) is None:
            raise
        raise ConfigError(f"{ENV_FLAGS[name]}:{rest}") from None
    return RunConfig(
        method=method,
        env=env,
        steps=start.steps if steps is None else steps,
        seeds=start.seeds if seeds is None else parse_seeds(seeds),
        data=start.data if data is None else data,
        demos=start.demos if demos is None else demos,
        workers=workers,
        ray_address=ray_address,
        eval_every=start.eval_every if eval_every is None else eval_every,
        eval_episodes=start.eval_episodes if eval_episodes is None else eval_episodes,
        algo={**start.algo, **(algo or {})},
    )


def algo_config(config: RunConfig) -> Any:
    """The method's config (PPOConfig or DAPGConfig) from the run's ``algo`` fields, each checked against the
    field's type (one line naming a bad one)."""
    cls = ALGO_CONFIGS.get(config.method)
    return cls(**config_options(config.method, cls, config.algo))


def _differences(old: dict[str, Any], new: dict[str, Any], prefix: str = "") -> list[str]:
    """'field (the run's: A, given: B)' for each field that differs; the environment's by its own fields."""
    out = []
    for k in new:
        if isinstance(old.get(k), dict) and isinstance(new[k], dict) and k == "env":
            out += _differences(old[k], new[k], f"{k}.")
        elif old.get(k) != new[k]:
            out.append(f"{prefix}{k} (the run's: {old.get(k)!r}, given: {new[k]!r})")
    return out


def prepare_run(out: Path, config: RunConfig, resume: bool) -> None:
    """Create the run folder (refusing to overwrite one), or check that a resumed run is the same run; a resume may
    add seeds (``config.json`` then lists them all) and change the budget and the sampler."""
    cfg_path = out / "config.json"
    new = config.to_dict()
    if resume:
        old = _stored_config(out)
        free = ("steps", "seeds", "workers", "ray_address")
        changed = _differences(
            {k: v for k, v in old.items() if k not in free}, {k: v for k, v in new.items() if k not in free}
        )
        if changed:
            raise DimeError(f"{out}: --resume with a different {'; '.join(changed)} than the run was started with")
        new["seeds"] = sorted(set(old.get("seeds", [])) | set(config.seeds))
    elif cfg_path.exists():
        raise DimeError(f"{out}: a run is already there: give another --out, or --resume it")
    out.mkdir(parents=True, exist_ok=True)
    cfg_path.write_text(json.dumps(new, indent=2))


def train_run(config: RunConfig, out: Path, resume: bool = False, progress: Progress | None = None) -> list[Path]:
    """Train every seed of ``config`` into ``out``; returns each seed's policy file."""
    from dime_cli.learn.nets import torch

    torch.set_num_threads(1)  # the samplers own the cores; small networks gain nothing from threads
    out = Path(out)
    algo_config(config)  # a bad --option fails before the run folder is made
    prepare_run(out, config, resume)
    policies = []
    for seed in config.seeds:
        folder = out / f"seed_{seed}"
        folder.mkdir(exist_ok=True)
        policies.append(TRAINERS.get(config.method)(config, seed, folder, resume, progress))
    return policies


def progress_row(
    iteration: int,
    env_steps: int,
    episodes: int,
    train: dict[str, float] | None,
    ev: dict[str, float] | None,
    wall: float,
    terms: list[str],
) -> dict[str, Any]:
    """One progress.csv row (empty cells where an iteration has no training batch or no evaluation)."""
    row: dict[str, Any] = {
        "iteration": iteration,
        "env_steps": env_steps,
        "episodes": episodes,
        "train_return": "" if train is None else round(train["return"], 4),
        "train_success": "" if train is None else round(train["success"], 4),
        "eval_success": "" if ev is None else round(ev["success"], 4),
        "eval_return": "" if ev is None else round(ev["return"], 4),
        "wall_time_s": round(wall, 3),
    }
    source = train if train is not None else ev
    for t in terms:
        row[f"reward_{t}"] = "" if source is None else round(source[f"reward_{t}"], 4)
    return row


def wall_clock() -> float:
    """Seconds on a monotonic clock (the CSV's wall_time_s accumulates these across resumes)."""
    return time.perf_counter()
