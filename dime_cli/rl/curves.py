"""The paper's Fig. 5: evaluation success against environment steps, mean +- 1 standard error over seeds, one panel
per task, one line per run (method), drawn from run folders of ``dime train`` (their ``progress.csv`` files)."""

from __future__ import annotations

import csv
import json
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dime_cli.errors import DimeError
from dime_cli.rl.env import RLEnvConfig, stored_env


@dataclass
class Curve:
    """One run's evaluation success over environment steps, over its seeds."""

    method: str
    """ppo, bcrl, dapg or npg."""
    task: str
    """Task name."""
    steps: np.ndarray
    """(K,) environment steps of the evaluation points (those all seeds reached)."""
    mean: np.ndarray
    """(K,) mean success over seeds."""
    sem: np.ndarray
    """(K,) standard error of the mean over seeds (0 with one seed)."""
    seeds: int
    """Number of seeds."""
    wall_s: float
    """Mean wall-clock seconds per seed."""
    turn: bool = False
    """The run observed the object's turn (``--turn``): labelled ``+turn``, drawn dashed."""
    options: str = ""
    """What the run set away from the defaults (:func:`run_options`; '' for none), so that two runs of one method
    tell apart in a legend."""

    @property
    def label(self) -> str:
        """The legend entry: method, ``+turn``, seeds, the run's options."""
        turn = " +turn" if self.turn else ""
        options = f", {self.options}" if self.options else ""
        return f"{self.method.upper()}{turn} ({self.seeds} seed{'s' if self.seeds > 1 else ''}{options})"


def run_options(cfg: dict[str, Any]) -> str:
    """A run's settings away from the defaults, from its ``config.json`` as :func:`_read_run` reads it: the
    ``--option`` fields, the action rate, horizon and action kind where not the defaults, the demonstrations
    where not the bundled ones (``k=v`` comma-separated; '' for none)."""
    parts = [f"{k}={v}" for k, v in (cfg.get("algo") or {}).items()]
    env, default = cfg["env"], RLEnvConfig()
    if env["action_hz"] != default.action_hz:
        parts.append(f"action_hz={env['action_hz']:g}")
    if env["horizon_s"] != default.horizon_s:
        parts.append(f"horizon={env['horizon_s']:g} s")
    if env["action"] != default.action:
        parts.append(f"action={env['action']}")
        if env["change_scale"] != default.change_scale:
            parts.append(f"change_scale={env['change_scale']:g}")
    if cfg.get("demos") is not None:
        parts.append(f"demos={cfg['demos']}")
    if cfg.get("data") is not None:
        parts.append(f"data={Path(cfg['data']).name}")
    return ", ".join(parts)


METRICS = {"eval": "eval_success", "train": "train_success"}
"""Curve metrics: the mean action on the held-out seeds (eval), or the sampled training rollouts' success (train,
what mjrl logs as success_rate during training)."""


def _read_run(run: Path) -> tuple[dict[str, Any], list[list[dict[str, str]]]]:
    """A run folder's ``config.json`` and each seed's ``progress.csv`` rows, in seed-folder order."""
    cfg_path = Path(run) / "config.json"
    if not cfg_path.is_file():
        raise DimeError(f"{run}: not a run folder of 'dime train' (no config.json)")
    seeds = []
    for f in sorted(Path(run).glob("seed_*/progress.csv")):
        with open(f, newline="") as fh:
            seeds.append(list(csv.DictReader(fh)))
    cfg = json.loads(cfg_path.read_text())
    return {**cfg, "env": stored_env(cfg["env"])}, seeds


def _mean_sem(values: Any) -> tuple[np.ndarray, np.ndarray]:
    """Mean over seeds (axis 0) and its standard error (0 with one seed)."""
    a = np.asarray(values, dtype=float)
    sem = a.std(axis=0, ddof=1) / np.sqrt(len(a)) if len(a) > 1 else np.zeros(a.shape[1:])
    return a.mean(axis=0), sem


def read_curve(run: Path, metric: str = "eval") -> Curve:
    """The curve of one run folder (``metric``: eval or train)."""
    if metric not in METRICS:
        raise DimeError(f"--metric: expected eval or train, got '{metric}'")
    column = METRICS[metric]
    cfg, seeds = _read_run(run)
    series, walls = [], []
    for all_rows in seeds:
        rows = [r for r in all_rows if r[column] != ""]
        if rows:
            series.append({int(r["env_steps"]): float(r[column]) for r in rows})
            walls.append(float(rows[-1]["wall_time_s"]))
    if not series:
        raise DimeError(f"{run}: no {column} rows yet in seed_*/progress.csv")
    common = sorted(set.intersection(*(set(s) for s in series)))
    mean, sem = _mean_sem([[s[k] for k in common] for s in series])
    return Curve(
        cfg["method"],
        cfg["env"]["task"],
        np.array(common),
        mean,
        sem,
        len(series),
        float(np.mean(walls)),
        bool(cfg["env"]["turn"]),
        run_options(cfg),
    )


@dataclass
class RunSummary:
    """One run's row of the results tables in docs/rl.md, from its ``progress.csv`` files: each figure is the mean
    over seeds, with ``*_sem`` the standard error of that mean (0 with one seed)."""

    method: str
    task: str
    turn: bool
    seeds: int
    env_steps: int
    """Environment steps of the seed that trained least (a run may be resumed seed by seed)."""
    start: float
    """Success of the starting policy (row 0: the BC start of DAPG and BCRL) on the held-out seeds."""
    start_sem: float
    last: float
    """Success of each seed's last evaluation."""
    last_sem: float
    last3: float
    """Each seed's mean over its last three evaluations (steadier than one 10-episode evaluation)."""
    last3_sem: float
    train_first: float
    """Success of the sampled training rollouts over each seed's first three iterations."""
    train_last: float
    """... and over its last three."""
    wall_s: float
    """Wall-clock seconds per seed (training and evaluations)."""
    options: str = ""
    """The run's settings away from the defaults (:func:`run_options`)."""

    def cells(self) -> list[str]:
        """The row's cells, in the order of :data:`SUMMARY_COLUMNS`."""

        def pm(mean: float, sem: float) -> str:
            return f"{100 * mean:.0f}% +- {100 * sem:.0f}"

        return [
            self.method.upper(),
            self.task,
            "+turn" if self.turn else "35-d",
            self.options or "-",
            str(self.seeds),
            f"{self.env_steps:,}",
            pm(self.start, self.start_sem),
            pm(self.last, self.last_sem),
            pm(self.last3, self.last3_sem),
            f"{100 * self.train_first:.0f}% -> {100 * self.train_last:.0f}%",
            f"{self.wall_s / 60:.1f} min",
        ]


SUMMARY_COLUMNS = [
    "method",
    "task",
    "observation",
    "options",
    "seeds",
    "env steps",
    "start (BC for DAPG, BCRL)",
    "last evaluation",
    "mean of the last 3 evaluations",
    "training-rollout success, first 3 -> last 3 iterations",
    "wall clock per seed",
]
"""The columns of a run summary (docs/rl.md's results tables)."""


def markdown_table(summaries: list[RunSummary]) -> str:
    """The summaries as a Markdown table, one row per run."""
    lines = ["| " + " | ".join(SUMMARY_COLUMNS) + " |", "|" + "---|" * len(SUMMARY_COLUMNS)]
    lines += ["| " + " | ".join(s.cells()) + " |" for s in summaries]
    return "\n".join(lines)


def summarize_run(run: Path) -> RunSummary:
    """The :class:`RunSummary` of one run folder (its seeds that have been evaluated)."""
    cfg, seeds = _read_run(run)
    start, last, last3, first_t, last_t, steps, walls = [], [], [], [], [], [], []
    for rows in seeds:
        evals = [float(r["eval_success"]) for r in rows if r["eval_success"] != ""]
        train = [float(r["train_success"]) for r in rows if r["train_success"] != ""]
        if not evals or rows[0]["eval_success"] == "":
            continue
        start.append(float(rows[0]["eval_success"]))
        last.append(evals[-1])
        last3.append(float(np.mean(evals[-3:])))
        first_t.append(float(np.mean(train[:3])) if train else np.nan)
        last_t.append(float(np.mean(train[-3:])) if train else np.nan)
        steps.append(int(rows[-1]["env_steps"]))
        walls.append(float(rows[-1]["wall_time_s"]))
    if not start:
        raise DimeError(f"{run}: no eval_success rows yet in seed_*/progress.csv")
    figures = [float(x) for values in (start, last, last3) for x in _mean_sem(values)]
    return RunSummary(
        cfg["method"],
        cfg["env"]["task"],
        bool(cfg["env"]["turn"]),
        len(start),
        min(steps),
        *figures,
        float(np.mean(first_t)),
        float(np.mean(last_t)),
        float(np.mean(walls)),
        run_options(cfg),
    )


def plot_curves(
    runs: list[Path],
    out: Path,
    baselines: dict[str, dict[str, float]] | None = None,
    dpi: int = 110,
    metric: str = "eval",
) -> list[Curve]:
    """Draw Fig. 5 from run folders into ``out`` (PNG); ``baselines``: task -> {name: success} drawn as dashed
    lines. Returns the curves."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    curves = [read_curve(r, metric) for r in runs]
    order = {"flip": 0, "spin": 1, "rotate": 2}
    tasks = sorted({c.task for c in curves}, key=lambda t: (order.get(t, 9), t))
    fig, axes = plt.subplots(1, len(tasks), figsize=(4.2 * len(tasks), 3.4), squeeze=False)
    colours = {"dapg": "tab:red", "bcrl": "tab:blue", "ppo": "tab:green", "npg": "tab:purple"}
    more = ["tab:orange", "tab:cyan", "tab:olive", "tab:brown", "tab:pink", "tab:gray"]
    for ax, task in zip(axes[0], tasks, strict=True):
        seen: dict[str, int] = {}
        for c in (c for c in curves if c.task == task):
            k = seen[c.method] = seen.get(c.method, -1) + 1  # a method's second run on a panel gets another colour
            col = colours.get(c.method) if k == 0 else more[(k - 1) % len(more)]
            label = textwrap.fill(c.label, 38)
            ax.plot(c.steps, 100 * c.mean, color=col, ls="--" if c.turn else "-", label=label)
            ax.fill_between(c.steps, 100 * (c.mean - c.sem), 100 * (c.mean + c.sem), color=col, alpha=0.2)
        for i, (name, value) in enumerate(sorted((baselines or {}).get(task, {}).items())):
            ax.axhline(100 * value, color="grey", ls=["--", ":"][i % 2], lw=1, label=f"{name} baseline")
        ax.set_title(task.capitalize())
        ax.set_xlabel("environment steps")
        ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x / 1000:g}k" if x else "0"))
        ax.set_ylim(-3, 103)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    axes[0][0].set_ylabel(
        "success (%), " + ("mean action, held-out seeds" if metric == "eval" else "training rollouts")
    )
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return curves
