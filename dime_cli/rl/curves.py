"""The paper's Fig. 5: evaluation success against environment steps, mean +- 1 standard error over seeds, one panel
per task, one line per run (method), drawn from run folders of ``dime train`` (their ``progress.csv`` files)."""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dime_cli.errors import DimeError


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

    @property
    def label(self) -> str:
        """The legend entry: method, ``+turn``, seeds."""
        turn = " +turn" if self.turn else ""
        return f"{self.method.upper()}{turn} ({self.seeds} seed{'s' if self.seeds > 1 else ''})"


METRICS = {"eval": "eval_success", "train": "train_success"}
"""Curve metrics: the mean action on the held-out seeds (eval), or the sampled training rollouts' success (train,
what mjrl logs as success_rate during training)."""


def read_curve(run: Path, metric: str = "eval") -> Curve:
    """The curve of one run folder (``metric``: eval or train)."""
    if metric not in METRICS:
        raise DimeError(f"--metric: expected eval or train, got '{metric}'")
    column = METRICS[metric]
    cfg_path = Path(run) / "config.json"
    if not cfg_path.is_file():
        raise DimeError(f"{run}: not a run folder of 'dime train' (no config.json)")
    cfg = json.loads(cfg_path.read_text())
    series, walls = [], []
    for f in sorted(Path(run).glob("seed_*/progress.csv")):
        with open(f, newline="") as fh:
            rows = [r for r in csv.DictReader(fh) if r[column] != ""]
        if rows:
            series.append({int(r["env_steps"]): float(r[column]) for r in rows})
            walls.append(float(rows[-1]["wall_time_s"]))
    if not series:
        raise DimeError(f"{run}: no {column} rows yet in seed_*/progress.csv")
    common = sorted(set.intersection(*(set(s) for s in series)))
    ys = np.array([[s[k] for k in common] for s in series])
    sem = ys.std(axis=0, ddof=1) / np.sqrt(len(ys)) if len(ys) > 1 else np.zeros(len(common))
    return Curve(
        cfg["method"],
        cfg["env"]["task"],
        np.array(common),
        ys.mean(axis=0),
        sem,
        len(ys),
        float(np.mean(walls)),
        bool(cfg["env"].get("turn", False)),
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

    curves = [read_curve(r, metric) for r in runs]
    order = {"flip": 0, "spin": 1, "rotate": 2}
    tasks = sorted({c.task for c in curves}, key=lambda t: (order.get(t, 9), t))
    fig, axes = plt.subplots(1, len(tasks), figsize=(4.2 * len(tasks), 3.4), squeeze=False)
    colours = {"dapg": "tab:red", "bcrl": "tab:blue", "ppo": "tab:green", "npg": "tab:purple"}
    for ax, task in zip(axes[0], tasks, strict=True):
        for c in (c for c in curves if c.task == task):
            col = colours.get(c.method)
            ax.plot(c.steps, 100 * c.mean, color=col, ls="--" if c.turn else "-", label=c.label)
            ax.fill_between(c.steps, 100 * (c.mean - c.sem), 100 * (c.mean + c.sem), color=col, alpha=0.2)
        for i, (name, value) in enumerate(sorted((baselines or {}).get(task, {}).items())):
            ax.axhline(100 * value, color="grey", ls=["--", ":"][i % 2], lw=1, label=f"{name} baseline")
        ax.set_title(task.capitalize())
        ax.set_xlabel("environment steps")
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
