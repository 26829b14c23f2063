"""dime table's folder: every finished cell is logged as it ends, and --resume runs only the cells not there."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from dime_cli import interrupts
from dime_cli.errors import DimeError
from dime_cli.learn import benchmark
from dime_cli.learn.benchmark import CellRun, planned_runs, run_benchmark
from dime_cli.learn.runner import SerialRunner

ARGS = {"demos": 2, "trials": 2, "seed": 0, "networks": 2}


def _trials(folder: Path) -> dict[tuple[str, str, int], list[dict]]:
    lines = (folder / "cells.jsonl").read_text().splitlines()
    return {(d["row"], d["column"], d["network"]): d["trials"] for d in map(json.loads, lines)}


def _counting(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    calls: list[str] = []
    real = benchmark.evaluate

    def counted(policy, task, *args, **kwargs):
        calls.append(task)
        return real(policy, task, *args, **kwargs)

    monkeypatch.setattr(benchmark, "evaluate", counted)
    return calls


def test_planned_runs_train_seeded_learners_per_network() -> None:
    runs = planned_runs(["hold", "inn", "bc"], ["flip", "spin"], 3)
    assert runs[:4] == [("hold", "flip", 0), ("hold", "spin", 0), ("inn", "flip", 0), ("inn", "spin", 0)]
    assert [k for m, c, k in runs if (m, c) == ("bc", "flip")] == [0, 1, 2]


def test_resume_runs_only_the_missing_cells(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    straight, parts = tmp_path / "straight", tmp_path / "parts"
    full = run_benchmark(["hold", "inn"], ["flip"], out=straight, **ARGS)
    calls = _counting(monkeypatch)
    run_benchmark(["hold"], ["flip"], out=parts, **ARGS)
    assert calls == ["flip"]
    resumed = run_benchmark(["hold", "inn"], ["flip"], out=parts, resume=True, **ARGS)
    assert calls == ["flip", "flip"]  # only INN ran again
    assert _trials(parts) == _trials(straight)
    assert resumed.to_markdown() == full.to_markdown()
    assert (parts / "table.md").read_text() == (straight / "table.md").read_text()
    header = (parts / "table.csv").read_text().splitlines()[0]
    assert header.endswith("train_s,eval_s,judged_on") and len((parts / "table.csv").read_text().splitlines()) == 3


def test_a_folder_with_cells_needs_resume_and_the_same_settings(tmp_path: Path) -> None:
    run_benchmark(["hold"], ["flip"], out=tmp_path, **ARGS)
    before = (tmp_path / "cells.jsonl").read_bytes()
    with pytest.raises(DimeError, match="cells.jsonl: holds the cells of an earlier table; pass --resume"):
        run_benchmark(["hold"], ["flip"], out=tmp_path, **ARGS)
    with pytest.raises(DimeError, match="table.json: 'trials' was 2, this run asks 3"):
        run_benchmark(["hold"], ["flip"], out=tmp_path, resume=True, **{**ARGS, "trials": 3})
    assert (tmp_path / "cells.jsonl").read_bytes() == before  # nothing recorded was touched


def test_a_line_cut_short_runs_its_cell_again(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    run_benchmark(["hold", "random"], ["flip"], out=tmp_path, **ARGS)
    log = tmp_path / "cells.jsonl"
    whole = log.read_text()
    before = _trials(tmp_path)
    first, second = whole.splitlines()
    log.write_text(first + "\n" + second[: len(second) // 2])  # killed while writing the second cell
    calls = _counting(monkeypatch)
    run_benchmark(["hold", "random"], ["flip"], out=tmp_path, resume=True, **ARGS)
    assert calls == ["flip"] and _trials(tmp_path) == before and len(log.read_text().splitlines()) == 2
    log.write_text("not json\n" + whole)
    with pytest.raises(DimeError, match="cells.jsonl: line 1 is not a finished cell"):
        run_benchmark(["hold", "random"], ["flip"], out=tmp_path, resume=True, **ARGS)


def test_ctrl_c_keeps_the_finished_cells(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    real = benchmark.evaluate

    def interrupted_second(policy, task, *args, **kwargs):
        if (tmp_path / "cells.jsonl").exists():
            raise KeyboardInterrupt
        return real(policy, task, *args, **kwargs)

    monkeypatch.setattr(benchmark, "evaluate", interrupted_second)
    result = run_benchmark(["hold", "random"], ["flip"], out=tmp_path, **ARGS)
    assert result.interrupted and [(r.row, r.column) for r in result.runs] == [("hold", "flip")]
    assert list(_trials(tmp_path)) == [("hold", "flip", 0)]
    assert "| hold (first fingertips) |" in (tmp_path / "table.md").read_text()


def test_cell_run_round_trips_through_json(tmp_path: Path) -> None:
    result = run_benchmark(["hold"], ["spin"], **ARGS)
    run = result.runs[0]
    again = CellRun.from_json(json.loads(json.dumps(run.to_json())))
    assert again.result.trials == run.result.trials and again.result.task == "spin"
    assert (again.row, again.column, again.network) == ("hold", "spin", 0)
    assert all(90 <= t.goal_deg <= 150 for t in again.result.trials)  # spin's drawn goals, kept in the log
    old = run.to_json()
    for t in old["trials"]:
        del t["goal_deg"]  # a log written before the field: it still resumes
    assert [t.goal_deg for t in CellRun.from_json(old).result.trials] == [None, None]


def test_rotate_90_is_judged_on_the_rotate_180_episodes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """One evaluation per row gives both rotate cells, and the Rotate 90 cell is the one its own evaluation gives."""
    own = run_benchmark(["scripted"], ["rotate90"], **ARGS)
    calls = _counting(monkeypatch)
    both = run_benchmark(["hold", "scripted"], ["rotate90", "rotate180"], out=tmp_path, **ARGS)
    assert calls == ["rotate", "rotate"]  # one per row, not one per cell
    runs = {(r.row, r.column): r for r in both.runs}
    assert runs[("scripted", "rotate90")].result.trials == own.runs[0].result.trials
    judged = runs[("scripted", "rotate90")]
    assert judged.judged_on == "rotate180" and judged.eval_s == 0 and judged.train_s == 0
    assert runs[("scripted", "rotate180")].judged_on == "" and both.columns() == ["rotate90", "rotate180"]
    assert [t.outcome for t in own.runs[0].result.trials] == ["success", "success"]
    resumed = run_benchmark(["hold", "scripted"], ["rotate90", "rotate180"], out=tmp_path, resume=True, **ARGS)
    assert calls == ["rotate", "rotate"] and resumed.to_markdown() == both.to_markdown()
    assert "rotate180" in (tmp_path / "table.csv").read_text().splitlines()[1]  # judged_on, in the CSV


class _StopsOnSecondBatch(SerialRunner):
    """Ctrl-C inside the second evaluation, after its first trial."""

    def __init__(self) -> None:
        self.batches = 0

    def run(self, policy, jobs, progress=None):
        self.batches += 1
        if self.batches == 2:
            super().run(policy, jobs[:1], progress)
            raise KeyboardInterrupt
        return super().run(policy, jobs, progress)


def test_ctrl_c_inside_an_evaluation_says_only_what_the_table_kept(tmp_path: Path) -> None:
    interrupts.reset()
    result = run_benchmark(["hold", "random"], ["flip"], out=tmp_path, runner=_StopsOnSecondBatch(), **ARGS)
    assert result.interrupted and list(_trials(tmp_path)) == [("hold", "flip", 0)]
    assert interrupts.summary() == f"kept 1 finished cell in {tmp_path / 'cells.jsonl'}"  # not the dropped trial
    interrupts.reset()


def test_replay_replays_demonstration_k_as_network_k(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Replay is a row per demonstration, as a learned row is one per network: its cell is a mean and spread."""
    from dime_cli.learn import evaluate as ev
    from dime_cli.learn.bundled import DATA_DIR

    made: list[tuple[str, int]] = []
    real = ev.make_policy

    def recorded(spec, task, episode=0, *args, **kwargs):
        made.append((spec, episode))
        return real(spec, task, episode, *args, **kwargs)

    monkeypatch.setattr(ev, "make_policy", recorded)
    assert [k for m, _, k in planned_runs(["hold", "replay"], ["flip"], 3) if m == "replay"] == [0, 1, 2]
    table = run_benchmark(["hold", "replay"], ["flip"], **ARGS)
    assert made == [("hold", 0), ("replay", 0), ("replay", 1)]
    assert "n=2" in table.cell_text("replay", "flip") and "n=" not in table.cell_text("hold", "flip")
    for run in table.runs[1:]:  # each network's trials are those of `dime eval --policy replay --episode k`
        policy, hz = real("replay", "flip", run.network, DATA_DIR / "flip")
        assert ev.evaluate(policy, "flip", 2, 0, {}, hz).trials == run.result.trials
    assert "Replay: network k replays demonstration k" in table.caption
