"""Fig. 5 from run folders: mean and standard error over seeds at the steps every seed reached."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from dime_cli.errors import DimeError
from dime_cli.rl.curves import SUMMARY_COLUMNS, markdown_table, plot_curves, read_curve, summarize_run
from dime_cli.rl.run import CSV_FIELDS


def _run(folder: Path, method: str, task: str, series: list[list[float]], turn: bool = False) -> Path:
    folder.mkdir()
    (folder / "config.json").write_text(json.dumps({"method": method, "env": {"task": task, "turn": turn}}))
    for s, values in enumerate(series):
        (folder / f"seed_{s}").mkdir()
        with open(folder / f"seed_{s}" / "progress.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, CSV_FIELDS)
            w.writeheader()
            for i, v in enumerate(values):
                row = {f: "" for f in CSV_FIELDS}
                row.update(iteration=i, env_steps=100 * i, eval_success=v, wall_time_s=10.0 * i)
                w.writerow(row)
    return folder


def test_mean_and_standard_error_over_seeds(tmp_path: Path) -> None:
    run = _run(tmp_path / "d", "dapg", "flip", [[0.0, 0.5, 1.0], [0.2, 0.7], [0.4, 0.6, 0.8]])
    c = read_curve(run)
    np.testing.assert_array_equal(c.steps, [0, 100])  # the steps all three seeds reached
    np.testing.assert_allclose(c.mean, [0.2, 0.6])
    np.testing.assert_allclose(c.sem, [0.2 / np.sqrt(3), 0.1 / np.sqrt(3)])
    assert c.seeds == 3 and c.wall_s == pytest.approx(np.mean([20.0, 10.0, 20.0]))
    other = _run(tmp_path / "p", "ppo", "spin", [[0.0, 0.0]])
    turned = _run(tmp_path / "t", "dapg", "spin", [[0.0, 0.1], [0.1, 0.1]], turn=True)
    out = tmp_path / "fig.png"
    curves = plot_curves([run, other, turned], out, {"flip": {"hold": 0.0, "random": 0.1}})
    assert [x.task for x in curves] == ["flip", "spin", "spin"] and out.stat().st_size > 5000
    assert [x.label for x in curves] == ["DAPG (3 seeds)", "PPO (1 seed)", "DAPG +turn (2 seeds)"]
    with pytest.raises(DimeError, match="not a run folder"):
        read_curve(tmp_path)


def test_runs_of_one_method_with_other_settings_tell_apart(tmp_path: Path) -> None:
    base = _run(tmp_path / "a", "bcrl", "flip", [[0.0, 0.5]])
    tuned = _run(tmp_path / "b", "bcrl", "flip", [[0.0, 0.7]])
    env = {"task": "flip", "action_hz": 30.0, "horizon_s": 2.0, "action": "change", "change_scale": 0.2}
    cfg = {"method": "bcrl", "env": env, "demos": 10, "data": "/x/demos_spin150",
           "algo": {"learning_rate": 0.0001, "episodes_per_env": 8}}  # fmt: skip
    (tuned / "config.json").write_text(json.dumps(cfg))
    labels = [c.label for c in plot_curves([base, tuned], tmp_path / "fig.png")]
    options = (
        "learning_rate=0.0001, episodes_per_env=8, action_hz=30, horizon=2 s, action=change, change_scale=0.2, "
        "demos=10, data=demos_spin150"
    )
    assert labels == ["BCRL (1 seed)", f"BCRL (1 seed, {options})"]
    assert [summarize_run(r).cells()[3] for r in (base, tuned)] == ["-", options]


def test_a_run_summary_is_the_docs_table_row(tmp_path: Path) -> None:
    run = _run(tmp_path / "d", "dapg", "flip", [[0.2, 0.4, 0.6, 0.8, 1.0], [0.0, 0.0, 0.2, 0.4]], turn=True)
    for s, train in enumerate([[0.1, 0.2, 0.3, 0.7, 0.8], [0.0, 0.3, 0.3, 0.6]]):
        path = run / f"seed_{s}" / "progress.csv"
        with open(path, newline="") as fh:
            rows = list(csv.DictReader(fh))
        for row, t in zip(rows[1:], train[1:], strict=True):  # row 0 (the start) has no training rollouts
            row["train_success"] = t
        with open(path, "w", newline="") as fh:
            w = csv.DictWriter(fh, CSV_FIELDS)
            w.writeheader()
            w.writerows(rows)
    s = summarize_run(run)
    assert (s.method, s.task, s.turn, s.seeds, s.env_steps) == ("dapg", "flip", True, 2, 300)
    assert s.start == pytest.approx(0.1) and s.start_sem == pytest.approx(0.1)
    assert s.last == pytest.approx(0.7) and s.last_sem == pytest.approx(0.3)  # 1.0 and 0.4
    assert s.last3 == pytest.approx((0.8 + 0.2) / 2)  # (0.6 + 0.8 + 1.0) / 3 and (0.0 + 0.2 + 0.4) / 3
    # training rows 1.. : seed 0 (0.2, 0.3, 0.7, 0.8), seed 1 (0.3, 0.3, 0.6)
    assert s.train_first == pytest.approx((0.4 + 0.4) / 2) and s.train_last == pytest.approx((0.6 + 0.4) / 2)
    assert s.wall_s == pytest.approx(35.0)  # 40 s and 30 s
    assert s.cells()[:9] == ["DAPG", "flip", "+turn", "-", "2", "300", "10% +- 10", "70% +- 30", "50% +- 30"]
    assert s.cells()[9:] == ["40% -> 50%", "0.6 min"] and len(SUMMARY_COLUMNS) == len(s.cells())
    header, rule, row = markdown_table([s]).splitlines()
    assert header.count("|") == rule.count("|") == row.count("|") == len(SUMMARY_COLUMNS) + 1
