"""Smoke tests of dime train / eval / benchmark with tiny budgets, and the core without the learn extra."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from dime_cli.cli import main
from dime_cli.learn.benchmark import DATA_DIR

REPO = Path(__file__).resolve().parents[1]


def test_train_and_eval(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    inn = tmp_path / "inn.npz"
    assert main(["train", "inn", "--data", str(DATA_DIR / "flip"), "--out", str(inn), "--demos", "3"]) == 0
    assert main(["eval", "--policy", str(inn), "--task", "flip", "--trials", "1"]) == 0
    assert "inn policy on flip" in capsys.readouterr().out
    assert main(["eval", "--policy", str(inn), "--task", "spin", "--trials", "1"]) == 2  # refused: one-line error
    assert "refuses observations of task 'spin'" in capsys.readouterr().err


def test_eval_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["eval", "--policy", "scripted", "--task", "flip", "--trials", "1", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["policy"] == "scripted" and data["trials"] == 1 and len(data["wilson95"]) == 2


def test_eval_runs_the_scripted_operator_with_the_gait_it_is_given(capsys: pytest.CaptureFixture[str]) -> None:
    args = ["eval", "--policy", "scripted", "--task", "spin", "--trials", "1", "--workers", "1", "--json"]
    times = []
    for gait in ([], ["--gait", "push_step_deg=30"]):  # shorter strokes (default 40 degrees): a different spin
        assert main([*args, *gait]) == 0
        result = json.loads(capsys.readouterr().out)
        (trial,) = result["episodes"]
        times.append(trial["time"])
        assert trial["outcome"] == "success" and abs(trial["angle_deg"] - trial["goal_deg"]) <= 5
        assert result["settings"].get("gait", {}) == ({"push_step_deg": 30.0} if gait else {})  # says how it ran
    assert times[0] != times[1], times


def test_eval_takes_task_options(capsys: pytest.CaptureFixture[str]) -> None:
    args = ["eval", "--policy", "hold", "--task", "spin", "--trials", "2", "--workers", "1", "--json"]
    assert main([*args, "--option", "time_limit=0.5"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["task_options"] == {"time_limit": 0.5}
    assert [e["outcome"] for e in data["episodes"]] == ["timeout"] * 2
    assert all(0 < e["time"] <= 0.5 + 1e-9 for e in data["episodes"])  # the default limit is 10 s
    goals = [e["goal_deg"] for e in data["episodes"]]  # each reset's drawn goal, 120 +- 30
    assert all(90 <= g <= 150 for g in goals) and goals[0] != goals[1], goals
    assert main([*args, "--option", "target_noise_deg=0", "--option", "time_limit=0.2"]) == 0
    assert [e["goal_deg"] for e in json.loads(capsys.readouterr().out)["episodes"]] == [120.0, 120.0]
    assert main([*args, "--option", "angle=3"]) == 2
    assert "task 'spin' has no option 'angle'" in capsys.readouterr().err


def test_ctrl_c_in_eval_says_how_many_trials_it_kept(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from dime_cli.learn import runner

    real = runner.SerialRunner.run

    def stops_after_one(self, policy, jobs, progress=None):
        real(self, policy, jobs[:1], progress)
        raise KeyboardInterrupt

    monkeypatch.setattr(runner.SerialRunner, "run", stops_after_one)
    assert main(["eval", "--policy", "scripted", "--task", "flip", "--trials", "3", "--workers", "1"]) == 130
    captured = capsys.readouterr()
    assert "interrupted after 1 of 3 trials" in captured.out
    assert captured.err.strip().splitlines()[-1] == "interrupted: kept 1 of 3 trials"


@pytest.mark.parametrize(
    "method,extra",
    [
        ("bc", ["--epochs", "1", "--preset", "norm+noise+chunk"]),
        ("vbc", ["--epochs", "1", "--option", "image_size=32"]),
        ("vinn", ["--epochs", "1", "--option", "byol_image_size=32", "--option", "byol_width=8"]),
    ],
)
def test_train_torch_learners(tmp_path: Path, method: str, extra: list[str]) -> None:
    pytest.importorskip("torch", reason="the learn extra (torch) is not installed")
    out = tmp_path / f"{method}.npz"
    assert main(["train", method, "--data", str(DATA_DIR / "flip"), "--out", str(out), "--demos", "2", *extra]) == 0
    assert out.stat().st_size > 0


def test_benchmark_writes_table_csv_png(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib", reason="the learn extra (matplotlib) is not installed")
    assert (
        main(
            [
                "benchmark",
                "--tasks",
                "flip",
                "--methods",
                "inn",
                "--demos",
                "2",
                "--trials",
                "1",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    md = (tmp_path / "table.md").read_text()
    assert "| INN (state) |" in md and "Flip" in md
    assert (tmp_path / "table.csv").read_text().startswith("row,column,task,network")
    assert (tmp_path / "table.png").read_bytes()[:4] == b"\x89PNG"


def test_record_scripted(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from dime_cli.episodes import schema as S
    from dime_cli.episodes.reader import Episode

    assert (
        main(
            [
                "record",
                "--operator",
                "scripted",
                "--task",
                "flip",
                "--count",
                "1",
                "--seed",
                "5",  # a reset the scripted operator lands (it misses 2 of seeds 0-9 on flip)
                "--robot-image-size",
                "32",
                "--joint-state-hz",
                "5",
                "--state-hz",
                "5",
                "--tf-hz",
                "0",
                "--after-success",
                "0.4",
                "--gait",
                "curl=0.8",  # its default: the episode is the same, and its metadata names the gait it ran
                "--robot-image-quality",
                "smooth",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    assert "\n1/1 successful\n" in capsys.readouterr().out
    (path,) = tmp_path.glob("flip-*.mcap")
    ep = Episode(path)
    assert ep.success and ep.meta["operator"] == "scripted" and ep.counts.get(S.TF, 0) == 0
    assert json.loads(ep.meta["gait"]) == {"curl": 0.8} and ep.meta["robot_image_quality"] == "smooth"
    # success_time_s is rounded to the ms, so it may lie up to half a ms above the true time
    assert float(ep.outcome["duration_s"]) >= float(ep.outcome["success_time_s"]) + 0.4 - 5e-4 - 1e-9
    assert main(["record", "--task", "flip", "--source", "demo", "--tf-hz", "5", "--out", str(tmp_path)]) == 2
    assert "--tf-hz applies to --operator scripted only" in capsys.readouterr().err
    bad = ["record", "--operator", "scripted", "--task", "flip", "--robot-image-quality", "glossy"]
    assert main([*bad, "--out", str(tmp_path / "bad")]) == 2 and not (tmp_path / "bad").exists()
    assert "--robot-image-quality: expected one of full, smooth, flat, got 'glossy'" in capsys.readouterr().err


def test_record_scripted_with_task_options(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from dime_cli.episodes.reader import Episode

    args = ["record", "--operator", "scripted", "--task", "spin", "--robot-image-hz", "0", "--seed", "3"]
    goal = ["--option", "target_noise_deg=0", "--option", "target_angle_deg=100", "--option", "hold_s=0.2"]
    assert main([*args, *goal, "--out", str(tmp_path)]) == 0
    assert "\n1/1 successful\n" in capsys.readouterr().out
    (path,) = tmp_path.glob("spin-*.mcap")
    ep = Episode(path)
    recorded = json.loads(ep.meta["task_options"])  # the whole config: a later default cannot change it
    assert {k: recorded[k] for k in ("target_noise_deg", "target_angle_deg", "hold_s")} == {
        "target_noise_deg": 0,
        "target_angle_deg": 100,
        "hold_s": 0.2,
    }
    assert recorded["time_limit"] == 10.0 and recorded["tolerance_deg"] == 5.0  # and the defaults it ran with
    from dime_cli.loop.replay import ReplayConfig, replay_episode

    replayed = replay_episode(path, ReplayConfig(speed=0, headless=True))  # the task rebuilt from the whole config
    assert replayed.match and replayed.tip_error_max < 1e-6
    # the operator stopped at the option's goal: a success of the default 120 +- 30 would not be judged at 100
    assert ep.success and abs(float(ep.outcome["angle_deg"]) - 100) <= 5


def test_bad_input_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", "knn", "--data", str(DATA_DIR / "flip"), "--out", str(tmp_path / "x.npz")]) == 2
    assert "unknown method 'knn'" in capsys.readouterr().err
    assert main(["eval", "--policy", str(tmp_path / "none.npz"), "--task", "flip"]) == 2
    assert "no such policy file" in capsys.readouterr().err


def test_core_works_without_the_learn_extra(tmp_path: Path) -> None:
    # torch, gymnasium and matplotlib made unimportable: INN still works, torch learners give the one-line hint.
    code = f"""
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('torch', 'gymnasium', 'matplotlib'):
            raise ImportError(name)
sys.meta_path.insert(0, Block())
import numpy as np
from dime_cli.learn.inn import INNPolicy
from dime_cli.learn.policy import Observation
p = INNPolicy('rotate', np.zeros((2, 15)), np.ones((2, 12)))
assert p.act(Observation(np.zeros(15), 'rotate')).shape == (4, 3)
from dime_cli.cli import main
inn = {str(tmp_path / "inn.npz")!r}  # INN trains and evaluates: the torch learners' modules do not hide it
assert main(['train', 'inn', '--data', {str(DATA_DIR / "flip")!r}, '--out', inn, '--demos', '2']) == 0
assert main(['eval', '--policy', inn, '--task', 'flip', '--trials', '1']) == 0
assert main(['train', 'vinn', '--data', {str(DATA_DIR / "flip")!r}, '--out', inn]) == 2
sys.exit(main(['train', 'bc', '--data', {str(DATA_DIR / "flip")!r}, '--out', {str(tmp_path / "bc.npz")!r}]))
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert r.returncode == 2, r.stderr
    assert "torch is not installed; install the learn extra: pip install 'dime-cli[learn]'" in r.stderr
