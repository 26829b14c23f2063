"""Run folders: CSV columns, refusing to overwrite, resume only the same run; seeds; one seed gives one run on every
rollout runner (DAPG's bit-for-bit resume is tested through the CLI in test_rl_cli.py, PPO's in test_rl_ppo.py)."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import numpy as np
import pytest

from dime_cli.errors import ConfigError, DimeError
from dime_cli.rl.env import RLEnvConfig
from dime_cli.rl.run import CSV_FIELDS, RunConfig, parse_seeds, run_config, train_run

TINY = RLEnvConfig(task="flip", horizon_s=0.3)


def _rows(folder: Path) -> list[dict[str, str]]:
    with open(folder / "progress.csv", newline="") as fh:
        return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in csv.DictReader(fh)]


def _config(method: str, steps: int) -> RunConfig:
    algo = {"episodes_per_iter": 2, "bc_epochs": 2} if method in ("dapg", "npg") else {}
    return RunConfig(method, TINY, steps=steps, seeds=[1], eval_episodes=1, algo=algo)


def test_a_run_folder_is_not_overwritten_and_resume_needs_the_same_run(tmp_path: Path) -> None:
    train_run(_config("npg", 6), tmp_path / "r")
    rows = _rows(tmp_path / "r" / "seed_1")
    assert [r["env_steps"] for r in rows] == ["0", "6"] and rows[0]["train_return"] == ""
    assert list(rows[0])[: len(CSV_FIELDS) - 1] == [f for f in CSV_FIELDS if f != "wall_time_s"]
    assert {"reward_position", "reward_orientation", "reward_success", "reward_dropped"} <= set(rows[1])
    with pytest.raises(DimeError, match="a run is already there"):
        train_run(_config("npg", 6), tmp_path / "r")
    other = _config("npg", 6)
    other.env = RLEnvConfig(task="flip", horizon_s=0.4)
    with pytest.raises(DimeError, match="different env"):
        train_run(other, tmp_path / "r", resume=True)
    with pytest.raises(DimeError, match="no run to resume"):
        train_run(_config("npg", 6), tmp_path / "none", resume=True)


def test_a_run_started_before_an_environment_field_existed_resumes_with_its_default(tmp_path: Path) -> None:

    train_run(_config("npg", 6), tmp_path / "r")
    path = tmp_path / "r" / "config.json"
    stored = json.loads(path.read_text())
    del stored["env"]["turn"]  # as written before RLEnvConfig.turn existed
    path.write_text(json.dumps(stored))
    train_run(_config("npg", 12), tmp_path / "r", resume=True)
    assert [r["env_steps"] for r in _rows(tmp_path / "r" / "seed_1")] == ["0", "6", "12"]
    stored["env"]["horizon_s"] = 0.4  # a field that differs still refuses the resume
    path.write_text(json.dumps(stored))
    with pytest.raises(DimeError, match="different env"):
        train_run(_config("npg", 18), tmp_path / "r", resume=True)


def test_parse_seeds() -> None:
    assert parse_seeds("0-3") == [0, 1, 2, 3] and parse_seeds("2,5") == [2, 5] and parse_seeds("7") == [7]
    with pytest.raises(ConfigError, match="--seeds"):
        parse_seeds("a-b")
    with pytest.raises(ConfigError, match="unknown RL method"):
        RunConfig("sac", TINY, 1, [0])


Run = tuple[list[dict[str, str]], dict[str, np.ndarray]]
"""A seed's progress.csv rows (wall time aside) and its policy arrays."""


def _dapg(folder: Path, steps: int, resume: bool = False, **runner: object) -> Run:
    config = RunConfig("dapg", TINY, steps=steps, seeds=[2], demos=1, eval_episodes=2, **runner)  # type: ignore[arg-type]
    config.algo = {"episodes_per_iter": 2, "bc_epochs": 2}
    (policy,) = train_run(config, folder, resume=resume)
    with np.load(policy) as f:
        return _rows(folder / "seed_2"), {k: f[k] for k in f.files if k != "meta"}


@pytest.fixture(scope="module")
def serial_dapg(tmp_path_factory: pytest.TempPathFactory) -> Run:
    """The reference: a whole tiny DAPG run in this process."""
    return _dapg(tmp_path_factory.mktemp("serial"), 12)


@pytest.mark.parametrize("where", ["process", "ray"])
def test_one_seed_gives_one_dapg_run_on_every_runner_and_across_a_resume(
    where: str, serial_dapg: Run, tmp_path: Path, request: pytest.FixtureRequest
) -> None:
    other = (
        {"workers": 2} if where == "process" else {"workers": 2, "ray_address": request.getfixturevalue("local_ray")}
    )
    serial_rows, serial_policy = serial_dapg
    assert [r["env_steps"] for r in serial_rows] == ["0", "6", "12"]
    _dapg(tmp_path / "split", 6)  # half the run in this process, the rest on the other runner
    for rows, policy in (_dapg(tmp_path / "other", 12, **other), _dapg(tmp_path / "split", 12, True, **other)):
        assert rows == serial_rows
        assert all(np.array_equal(policy[k], serial_policy[k]) for k in serial_policy)


def test_a_resume_takes_the_runs_settings_for_what_is_not_given_and_names_what_differs(tmp_path: Path) -> None:
    run = tmp_path / "r"
    started = run_config(
        "npg",
        run,
        False,
        task="flip",
        steps=6,
        seeds="1",
        horizon_s=0.3,
        eval_every=2,
        eval_episodes=1,
        algo={"episodes_per_iter": 2},
    )
    assert (started.env.action_hz, started.env.turn, started.demos) == (10.0, False, None)
    train_run(started, run)
    with pytest.raises(DimeError, match="no run to resume"):
        run_config("npg", tmp_path / "none", True)
    resumed = run_config("npg", run, True, steps=12)
    assert resumed.to_dict() == {**started.to_dict(), "steps": 12}
    assert run_config("npg", run, True).steps == 6  # nothing given: finish the run as it was started
    assert run_config("npg", run, True, seeds="3").seeds == [3]  # an added seed; config.json keeps both
    train_run(resumed, run, resume=True)
    assert [r["env_steps"] for r in _rows(run / "seed_1")] == ["0", "6", "12"]
    for given, named in [
        ({"eval_every": 1}, "eval_every (the run's: 2, given: 1)"),
        ({"horizon_s": 0.4}, "env.horizon_s (the run's: 0.3, given: 0.4)"),
        ({"task": "spin"}, "env.task (the run's: 'flip', given: 'spin')"),
        ({"algo": {"episodes_per_iter": 3}}, "algo"),
    ]:
        with pytest.raises(DimeError, match=re.escape(named)):
            train_run(run_config("npg", run, True, **given), run, resume=True)  # type: ignore[arg-type]
    with pytest.raises(DimeError, match="different method"):
        train_run(run_config("dapg", run, True), run, resume=True)
    with pytest.raises(DimeError, match="--task: 'npg' trains on a task"):
        run_config("npg", tmp_path / "new", False)


@pytest.mark.parametrize(
    ("given", "message"),
    [
        ({"action": "bogus"}, "--action: expected one of goal, change, got 'bogus'"),
        ({"action_hz": 7.0}, "--action-hz: expected a divisor of 300 Hz"),
    ],
)
def test_a_bad_environment_setting_names_its_flag(tmp_path: Path, given: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=f"^{re.escape(message)}"):
        run_config("ppo", tmp_path / "r", False, task="flip", **given)
    assert not (tmp_path / "r").exists()  # refused before the run's folder is made
