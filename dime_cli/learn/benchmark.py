"""The paper's Table I in simulation: the baselines, the scripted operator and each learner on every task.

Each learner is trained on the first ``demos`` demonstrations of a task (the bundled scripted sets by default),
``networks`` times with training seeds 0, 1, ... (a deterministic learner such as INN once), and every network is
evaluated over ``trials`` seeded episodes (seeds ``seed``, ``seed + 1``, ...; the bundled demonstrations use seeds
from 1000, so no evaluation episode starts where a demonstration did). A learned cell reports the mean success over
its networks and their spread; the baseline rows hold and random and the scripted operator are evaluated once on the
same seeds, and replay once per network, network k replaying demonstration k (one demonstration is as arbitrary a
draw as one trained network, so its cell is a mean and spread too). The paper's figures were measured on a real
hand: they are a separate table, not a column of this one. Output: a Markdown table, a CSV (one row per network and
cell, with its training and evaluation seconds) and a PNG bar chart, rewritten from ``cells.jsonl``, the log every
finished evaluation is appended to as it ends; a stopped table resumes from that log (:class:`TableFolder`).
"""

from __future__ import annotations

import csv
import json
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dime_cli import interrupts
from dime_cli.errors import DimeError
from dime_cli.learn.bundled import DATA_DIR
from dime_cli.learn.dataset import Demonstrations, load_demonstrations
from dime_cli.learn.evaluate import EvalResult, evaluate
from dime_cli.learn.runner import Runner, TrialResult
from dime_cli.learn.train import train_policy
from dime_cli.outputs import output_folder

COLUMNS: dict[str, tuple[str, str, dict[str, Any]]] = {
    "flip": ("Flip", "flip", {}),
    "spin": ("Spin", "spin", {}),
    "rotate90": ("Rotate 90", "rotate", {"target_angle_deg": 90.0}),
    "rotate180": ("Rotate 180", "rotate", {"target_angle_deg": 180.0}),
}
"""Benchmark column -> (heading, task, task options)."""

JUDGED_ON: dict[str, str] = {"rotate90": "rotate180"}
"""Column -> the column whose episodes also judge it when a table has both. A Rotate 90 trial is the start of the
Rotate 180 trial from the same seed (no policy sees the goal, and a cube turned 180 degrees has turned 90:
``Task.implied_by``), so one rollout gives both cells the outcomes their own evaluations would (tested): it saves
the Rotate 90 evaluations (38% of the simulated episode time of the cells measured both ways, docs/learning.md).
Such a cell's ``train_s`` and ``eval_s`` are 0 (its network and its episodes are the main cell's) and
``judged_on`` names the column."""

BASELINE_ROWS: dict[str, str] = {
    "hold": "hold (first fingertips)",
    "random": "random targets in the demos' box, 5 Hz",
    "replay": "replay of one demonstration, open loop",
    "scripted": "scripted operator (closed loop, 30 Hz)",
}
"""Rows that are not trained: baseline name -> label."""

PER_NETWORK_BASELINES = ("replay",)
"""Baselines evaluated once per network as the learned rows are: network k of replay replays demonstration k."""

METHODS: dict[str, tuple[str, str, dict[str, Any]]] = {
    "inn": ("INN (state)", "inn", {}),
    "bc": ("BC (state, paper's model)", "bc", {"preset": "paper"}),
    "bc-norm": ("BC (state, normalised)", "bc", {"preset": "norm"}),
    "bc-noise": ("BC (state, normalised + noise)", "bc", {"preset": "norm+noise"}),
    "bc-fixed": ("BC (state, norm + noise + chunk)", "bc", {"preset": "norm+noise+chunk"}),
    "vinn": ("VINN (image)", "vinn", {}),
    "vbc": ("BC (image, paper's model)", "vbc", {"preset": "paper"}),
}
"""Learned rows -> (label, learner, its options)."""

DETERMINISTIC = ("inn",)
"""Learners whose training has no seed: one network per cell, whatever ``networks`` says."""

SEED_OPTION = {"bc": "seed", "vbc": "seed", "vinn": "byol_seed"}
"""The training-seed option of each seeded learner."""

PAPER = {"inn": [80, 60, 100, 80], "bc": [0, 0, 0, 0], "vinn": [90, 0, 70, 50], "vbc": [0, 0, 0, 0]}
"""The paper's Table I (real Allegro hand, 10 trials each), in the column order above."""


def row_label(row: str) -> str:
    """The label of a row (baseline or learned)."""
    return BASELINE_ROWS[row] if row in BASELINE_ROWS else METHODS[row][0]


LOG = "cells.jsonl"
"""The table folder's log: one JSON line per finished (row, column, network), appended as it finishes."""
SETTINGS = "table.json"
"""The table folder's settings: what a resumed table must share with the run that started it."""


@dataclass(frozen=True)
class TableSettings:
    """What every cell of one table shares; ``--resume`` refuses a folder written with other settings."""

    demos: int
    """Demonstrations per task used for training."""
    trials: int
    """Evaluation episodes per network and cell."""
    seed: int
    """Seed of the first evaluation episode."""
    stream_hz: float
    """Rate targets stream at between two 5 Hz actions."""
    privileged: bool
    """Whether the policies observe the exact object position."""
    data: str
    """The demonstrations' folder."""
    overrides: dict[str, dict[str, Any]]
    """Learner options per row."""

    def to_json(self) -> dict[str, Any]:
        """JSON-ready form (``table.json``)."""
        return asdict(self)


@dataclass
class CellRun:
    """One finished evaluation of the table: a baseline, or one trained network of a learned cell."""

    row: str
    """Row (baseline or learner)."""
    column: str
    """Column (task and options)."""
    network: int
    """Training seed of the network (replay: the demonstration replayed; 0 for the other baselines and deterministic
    learners)."""
    result: EvalResult
    """Its trials."""
    train_s: float
    """Seconds spent making the policy: training the network (a baseline's is loading its demonstrations)."""
    eval_s: float
    """Seconds spent evaluating it (0 when judged on another column's episodes, as is ``train_s``)."""
    judged_on: str = ""
    """The column whose episodes judged it (:data:`JUDGED_ON`); empty: its own."""

    def to_json(self) -> dict[str, Any]:
        """One line of ``cells.jsonl``."""
        r = self.result
        return {
            "row": self.row,
            "column": self.column,
            "network": self.network,
            "task": r.task,
            "task_options": r.task_options,
            "policy": r.policy,
            "train_s": round(self.train_s, 3),
            "eval_s": round(self.eval_s, 3),
            "judged_on": self.judged_on,
            "trials": [asdict(t) for t in r.trials],
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> CellRun:
        """Read one line of ``cells.jsonl``."""
        result = EvalResult(
            data["task"], dict(data["task_options"]), data["policy"], [TrialResult(**t) for t in data["trials"]]
        )
        return cls(
            data["row"], data["column"], int(data["network"]), result, data["train_s"], data["eval_s"],
            data.get("judged_on", ""),
        )  # fmt: skip


def _networks(row: str, networks: int) -> list[int]:
    """Networks a row is evaluated with (training seeds; replay: demonstrations): one for the other baselines and
    deterministic learners."""
    if row in PER_NETWORK_BASELINES:
        return list(range(networks))
    if row in BASELINE_ROWS or METHODS[row][1] in DETERMINISTIC:
        return [0]
    return list(range(networks))


def planned_runs(methods: list[str], columns: list[str], networks: int) -> list[tuple[str, str, int]]:
    """Every (row, column, network) a table runs, in run order; an unknown row or column is a DimeError."""
    bad = [m for m in methods if m not in METHODS and m not in BASELINE_ROWS] + [c for c in columns if c not in COLUMNS]
    if bad:
        raise DimeError(
            f"unknown benchmark row or column '{bad[0]}' (rows: {', '.join([*BASELINE_ROWS, *METHODS])}; "
            f"columns: {', '.join(COLUMNS)})"
        )
    if networks < 1:
        raise DimeError(f"--networks: expected at least 1, got {networks}")
    return [(m, c, k) for m in methods for c in columns for k in _networks(m, networks)]


class TableFolder:
    """A table's output folder: its settings, the log of finished cells, and the table files rewritten from it."""

    def __init__(self, out: Path, settings: TableSettings, resume: bool) -> None:
        self.out = output_folder(out)
        self.log = self.out / LOG
        settings_path = self.out / SETTINGS
        self.done: dict[tuple[str, str, int], CellRun] = {}
        if self.log.exists() and self.log.stat().st_size > 0:
            if not resume:
                raise DimeError(
                    f"{self.log}: holds the cells of an earlier table; pass --resume to continue it, or another --out"
                )
            self._check(settings_path, settings)
            self._read()
        settings_path.write_text(json.dumps(settings.to_json(), indent=2) + "\n")

    def _check(self, path: Path, settings: TableSettings) -> None:
        try:
            earlier = json.loads(path.read_text())
        except (OSError, ValueError):
            raise DimeError(f"{path}: missing or not JSON; cannot check the table's settings to resume it") from None
        for key, value in settings.to_json().items():
            if earlier.get(key) != json.loads(json.dumps(value)):
                raise DimeError(
                    f"{path}: '{key}' was {earlier.get(key)!r}, this run asks {value!r}; resume with the same "
                    "settings, or start another --out"
                )

    def _read(self) -> None:
        lines = self.log.read_text().splitlines()
        for n, line in enumerate(lines, 1):
            try:
                run = CellRun.from_json(json.loads(line))
            except (ValueError, KeyError, TypeError):
                if n == len(lines):  # a line cut short by a kill: drop it (atomically), and its cell runs again
                    tmp = self.log.with_name(self.log.name + ".tmp")
                    tmp.write_text("".join(json.dumps(r.to_json()) + "\n" for r in self.done.values()))
                    tmp.replace(self.log)
                    break
                raise DimeError(f"{self.log}: line {n} is not a finished cell") from None
            self.done[(run.row, run.column, run.network)] = run

    def add(self, run: CellRun) -> None:
        """Append a finished cell to the log (flushed to disk) and keep it."""
        with open(self.log, "a") as fh:
            fh.write(json.dumps(run.to_json()) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
        self.done[(run.row, run.column, run.network)] = run


@dataclass
class BenchmarkResult:
    """All cells of one benchmark run."""

    demos: int
    """Demonstrations per task used for training."""
    trials: int
    """Evaluation episodes per network and cell."""
    seed: int = 0
    """Seed of the first evaluation episode."""
    caption: str = ""
    """What was run (learner settings), written under the table."""
    runs: list[CellRun] = field(default_factory=list)
    """Every finished evaluation, in run order."""
    interrupted: bool = False
    """Ctrl-C stopped the table: ``cells`` holds the evaluations finished before it."""

    @property
    def cells(self) -> dict[tuple[str, str], list[EvalResult]]:
        """(row, column) -> one evaluation per trained network (one for the baselines)."""
        cells: dict[tuple[str, str], list[EvalResult]] = {}
        for run in self.runs:
            cells.setdefault((run.row, run.column), []).append(run.result)
        return cells

    def rows(self) -> list[str]:
        """Rows, in run order."""
        return list(dict.fromkeys(m for m, _ in self.cells))

    def columns(self) -> list[str]:
        """Columns, in run order."""
        return list(dict.fromkeys(c for _, c in self.cells))

    def cell_text(self, row: str, column: str) -> str:
        """One cell: success % and its Wilson interval (one network), or mean +- sd and the range over networks."""
        results = self.cells.get((row, column))
        if not results:
            return ""
        rates = np.array([100 * r.success_rate for r in results])
        if len(results) == 1:
            lo, hi = results[0].interval
            return f"{rates[0]:.0f}% [{100 * lo:.0f}-{100 * hi:.0f}]"
        return f"{rates.mean():.0f}% +- {rates.std(ddof=1):.0f} ({rates.min():.0f}-{rates.max():.0f}, n={len(rates)})"

    def to_markdown(self) -> str:
        """The simulated table as Markdown."""
        cols = self.columns()
        lines = ["| policy | " + " | ".join(COLUMNS[c][0] for c in cols) + " |", "|---|" + "---|" * len(cols)]
        for m in self.rows():
            lines.append(f"| {row_label(m)} | " + " | ".join(self.cell_text(m, c) for c in cols) + " |")
        return "\n".join(lines) + "\n"

    def paper_markdown(self) -> str:
        """The paper's real-hand Table I for the learned rows of this run (a different hand, objects and trials)."""
        cols = self.columns()
        rows = [m for m in self.rows() if METHODS.get(m, ("", m, {}))[1] in PAPER or m in PAPER]
        lines = ["| policy (paper, real hand) | " + " | ".join(COLUMNS[c][0] for c in cols) + " |"]
        lines.append("|---|" + "---|" * len(cols))
        for m in rows:
            ref = PAPER.get(m) or PAPER[METHODS[m][1]]
            lines.append(f"| {row_label(m)} | " + " | ".join(f"{ref[list(COLUMNS).index(c)]}%" for c in cols) + " |")
        return "\n".join(lines) + "\n"

    def write(self, out: Path, chart: bool = True) -> list[Path]:
        """Write ``table.md``, ``table.csv`` and (with ``chart``) ``table.png`` into ``out``; returns the paths."""
        out = Path(out)
        output_folder(out)
        md = out / "table.md"
        md.write_text(
            f"Success rates in MuJoCo: {self.trials} trials per network and cell (evaluation seeds {self.seed}-"
            f"{self.seed + self.trials - 1}), {self.demos} demonstrations per task. One network: success % [95% "
            f"Wilson interval]; several: mean +- sd (min-max, n networks).\n\n"
            + self.to_markdown()
            + (f"\n{self.caption}\n" if self.caption else "")
            + "\nThe paper's Table I, measured on a real Allegro hand with 10 trials per cell (not comparable cell "
            "for cell):\n\n" + self.paper_markdown()
        )
        path_csv = out / "table.csv"
        with open(path_csv, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(
                ["row", "column", "task", "network", "trials", "successes", "success_rate", "demos", "seed"]
                + ["train_s", "eval_s", "judged_on"]
            )
            for run in self.runs:
                r = run.result
                w.writerow(
                    [run.row, run.column, r.task, run.network, len(r.trials), r.successes, f"{r.success_rate:.4f}"]
                    + [self.demos, self.seed, f"{run.train_s:.1f}", f"{run.eval_s:.1f}", run.judged_on]
                )
        if not chart or not self.cells:
            return [md, path_csv]
        png = out / "table.png"
        self.chart(png)
        return [md, path_csv, png]

    def chart(self, path: Path) -> None:
        """A grouped bar chart of the (mean) success rates with their spread."""
        from dime_cli.learn.extra import require

        matplotlib = require("matplotlib")
        matplotlib.use("Agg")
        plt = require("matplotlib.pyplot")
        cols, rows = self.columns(), self.rows()
        width = 0.8 / max(1, len(rows))
        fig, ax = plt.subplots(figsize=(2.2 + 1.6 * len(cols), 3.6))
        for i, m in enumerate(rows):
            xs, ys, err = [], [], [[], []]
            for j, c in enumerate(cols):
                results = self.cells.get((m, c))
                if not results:
                    continue
                rates = np.array([100 * r.success_rate for r in results])
                xs.append(j + (i - (len(rows) - 1) / 2) * width)
                ys.append(rates.mean())
                err[0].append(rates.mean() - rates.min())
                err[1].append(rates.max() - rates.mean())
            ax.bar(xs, ys, width, yerr=err, capsize=2, label=row_label(m))
        ax.set_xticks(range(len(cols)), [COLUMNS[c][0] for c in cols])
        ax.set_ylabel("success (%)")
        ax.set_ylim(0, 105)
        ax.set_title(f"dime in MuJoCo: {self.demos} demonstrations, {self.trials} trials per cell")
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)


def run_benchmark(
    methods: list[str],
    columns: list[str],
    demos: int = 10,
    trials: int = 10,
    seed: int = 0,
    data_dir: Path | None = None,
    overrides: dict[str, dict[str, Any]] | None = None,
    progress: Callable[[CellRun], None] | None = None,
    stream_hz: float = 30.0,
    networks: int = 3,
    privileged: bool = False,
    runner: Runner | None = None,
    out: Path | None = None,
    resume: bool = False,
) -> BenchmarkResult:
    """Evaluate every row (baselines, scripted, learners trained ``networks`` times) on every column.

    With ``out``, every finished (row, column, network) is appended to ``out/cells.jsonl`` as it finishes and the
    table files are rewritten from it, so a stopped table keeps its cells; ``resume`` skips the cells already there
    (the settings must match ``out/table.json``). Ctrl-C keeps the finished cells, drops the one running, and
    returns the table so far with ``interrupted`` set.
    """
    from dime_cli.learn.evaluate import make_policy

    plan = planned_runs(methods, columns, networks)
    data_dir = Path(data_dir) if data_dir is not None else DATA_DIR
    overrides = overrides or {}
    settings = TableSettings(demos, trials, seed, stream_hz, privileged, str(data_dir), overrides)
    folder = TableFolder(out, settings, resume) if out is not None else None
    result = BenchmarkResult(demos, trials, seed, _caption(methods, overrides))
    cache: dict[tuple[str, bool], Demonstrations] = {}

    def demos_of(task: str, images: bool) -> Demonstrations:
        key = (task, images)
        if key not in cache:
            cache[key] = load_demonstrations(data_dir / task, task, images=images).first(demos)
        return cache[key]

    trained_policies: dict[tuple[str, str, int], Any] = {}

    def finish(run: CellRun) -> None:
        result.runs.append(run)
        if folder is not None:
            if (run.row, run.column, run.network) not in folder.done:
                folder.add(run)
            result.write(folder.out, chart=False)
        if progress is not None:
            progress(run)

    def done(m: str, c: str, k: int) -> bool:
        return folder is not None and (m, c, k) in folder.done

    def later(m: str, c: str, k: int) -> bool:
        """Judged on the episodes of a column of this table that is still to run."""
        return JUDGED_ON.get(c) in columns and not done(m, JUDGED_ON[c], k)

    try:
        for m, c, k in plan:
            if folder is not None and (m, c, k) in folder.done:
                finish(folder.done[(m, c, k)])
                continue
            if later(m, c, k):
                continue  # finished with the column it is judged on
            judged = [j for j, on in JUDGED_ON.items() if on == c and j in columns and not done(m, j, k)]
            _, task, task_options = COLUMNS[c]
            start = time.perf_counter()
            if m in BASELINE_ROWS:
                policy, hz = make_policy(m, task, k, data_dir / task)  # replay: demonstration k
            else:
                if any(key[:2] != (m, task) for key in trained_policies):
                    trained_policies.clear()  # kept for one row and task: rotate 90 and 180 share the networks
                if (m, task, k) not in trained_policies:
                    trained_policies[(m, task, k)] = _train(m, task, k, demos_of, overrides)
                policy, hz = trained_policies[(m, task, k)], 5.0
            trained = time.perf_counter()
            r = evaluate(
                policy, task, trials, seed, task_options, hz, stream_hz=stream_hz, privileged=privileged,
                runner=runner, also=[COLUMNS[j][2] for j in judged],
            )  # fmt: skip
            if r.interrupted:
                raise KeyboardInterrupt
            evaluated = time.perf_counter()
            for j, judged_result in zip(judged, r.also, strict=True):
                finish(CellRun(m, j, k, judged_result, 0.0, 0.0, judged_on=c))  # its network is the main cell's
            finish(CellRun(m, c, k, r, trained - start, evaluated - trained))
    except KeyboardInterrupt:
        result.interrupted = True
        if folder is not None:
            n = len(folder.done)
            interrupts.note(f"{n} finished {'cell' if n == 1 else 'cells'} in {folder.log}")
    if folder is not None:
        result.write(folder.out)
    return result


def _train(
    method: str,
    task: str,
    network: int,
    demos_of: Callable[[str, bool], Demonstrations],
    overrides: dict[str, dict[str, Any]],
) -> Any:
    """Train network ``network`` (its training seed) of a learned row on ``task``."""
    _, learner, options = METHODS[method]
    options = {**options, **overrides.get(method, {})}
    demos = demos_of(task, learner in ("vinn", "vbc"))
    if learner not in DETERMINISTIC:
        options[SEED_OPTION[learner]] = network
    return train_policy(learner, demos, options)


def _caption(methods: list[str], overrides: dict[str, dict[str, Any]] | None) -> str:
    """The settings of the learned rows (INN's weights and k, as the issue asks Table I to state)."""
    parts = []
    if "replay" in methods:
        parts.append("Replay: network k replays demonstration k's 5 Hz actions, open loop.")
    if "inn" in methods:
        from dime_cli.learn.inn import INNConfig

        config = INNConfig(**(overrides or {}).get("inn", {}))
        parts.append(
            f"INN: k = {config.k}, weights (index, middle, ring, thumb, object) = {list(config.weights)} "
            f"(thumb priority), {config.estimator}/{config.weighting}, on standardized states; deterministic, so one "
            "network per cell."
        )
    seeded = [m for m in methods if m in METHODS and METHODS[m][1] not in DETERMINISTIC]
    if seeded:
        parts.append(f"{', '.join(seeded)}: one network per training seed 0, 1, ...")
    return " ".join(parts)
