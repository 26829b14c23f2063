"""Smoke tests of the RL commands with tiny budgets: dime train ppo|bcrl|dapg|npg, --resume (DAPG, bit for bit),
dime eval on an RL policy, dime plot curves, dime bench rl."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from dime_cli.cli import main

TINY = ["--task", "flip", "--horizon", "0.3", "--eval-episodes", "1"]


def _rows(run: Path) -> list[dict[str, str]]:
    with open(run / "seed_0" / "progress.csv", newline="") as fh:
        return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in csv.DictReader(fh)]


def test_dapg_resume_is_bit_for_bit_and_the_policy_evaluates(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    opts = [*TINY, "--demos", "2", "--option", "episodes_per_iter=2", "--option", "bc_epochs=2"]
    whole, split = tmp_path / "whole", tmp_path / "split"
    assert main(["train", "dapg", *opts, "--steps", "12", "--out", str(whole)]) == 0
    assert main(["train", "dapg", *opts, "--steps", "6", "--out", str(split)]) == 0
    # the resume gives only the new budget: the task, environment, demonstrations and DAPG options are the run's
    assert main(["train", "dapg", "--steps", "12", "--out", str(split), "--resume"]) == 0
    assert _rows(whole) == _rows(split) and [r["env_steps"] for r in _rows(whole)] == ["0", "6", "12"]
    a, b = (np.load(r / "seed_0" / "policy.npz") for r in (whole, split))
    assert all(np.array_equal(a[k], b[k]) for k in a.files)
    capsys.readouterr()
    assert main(["eval", "--policy", str(whole / "seed_0" / "policy.npz"), "--trials", "1"]) == 0
    assert "rl:dapg policy on flip" in (out := capsys.readouterr().out) and "\n1\t0\t0.0%\t" in out
    assert main(["eval", "--policy", str(whole / "seed_0" / "policy.npz"), "--task", "spin", "--trials", "1"]) == 2
    assert "trained for task 'flip', not 'spin'" in capsys.readouterr().err
    for flag in (["--option", "time_limit=1"], ["--action-hz", "30"], ["--privileged"]):
        assert main(["eval", "--policy", str(whole / "seed_0" / "policy.npz"), *flag]) == 2
        assert f"{flag[0]}: " in (err := capsys.readouterr().err) and "is an RL policy, which runs in" in err
    assert main(["eval", "--policy", str(whole / "seed_0" / "policy.npz"), "--trials", "1", "--sample", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["settings"]["sampled"] is True
    assert main(["eval", "--policy", "hold", "--task", "flip", "--trials", "1", "--sample"]) == 2
    assert "--sample: only an RL policy file draws its actions" in capsys.readouterr().err
    video = tmp_path / "dapg.mp4"
    assert main(["eval", "--policy", str(whole / "seed_0" / "policy.npz"), "--trials", "1", "--out", str(video)]) == 0
    assert f"wrote {video}" in capsys.readouterr().out and video.stat().st_size > 1000


@pytest.mark.parametrize("method", ["ppo", "bcrl", "npg"])
def test_each_rl_method_trains_and_plots(method: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    algo = {
        "ppo": ["--option", "n_envs=1", "--option", "episodes_per_env=1", "--option", "batch_size=3"],
        "bcrl": [
            "--demos",
            "1",
            "--option",
            "n_envs=1",
            "--option",
            "episodes_per_env=1",
            "--option",
            "batch_size=3",
            "--option",
            "bc_epochs=1",
        ],
        "npg": ["--option", "episodes_per_iter=1"],
    }[method]
    run = tmp_path / method
    assert main(["train", method, *TINY, *algo, "--steps", "3", "--seeds", "0-1", "--out", str(run)]) == 0
    assert (run / "seed_1" / "policy.npz").is_file() and (run / "seed_1" / "checkpoint.pt").is_file()
    fig = tmp_path / "fig.png"
    assert main(["plot", "curves", str(run), "--out", str(fig)]) == 0
    assert fig.stat().st_size > 1000 and "wall clock per seed" in capsys.readouterr().out
    assert main(["plot", "curves", str(run), "--out", str(fig), "--markdown", "--baselines", "--trials", "1"]) == 0
    printed = capsys.readouterr().out
    assert "baselines on flip, success on the held-out seeds 0-0: hold 0%, random " in printed  # hold never succeeds
    row = next(line for line in printed.splitlines() if line.startswith(f"| {method.upper()} |"))
    assert row.startswith(f"| {method.upper()} | flip | 35-d | ") and "horizon=0.3 s" in row and " | 2 | 3 | " in row


@pytest.mark.parametrize("method", ["dapg", "bcrl"])
def test_no_turn_trains_the_35_d_observation_and_evaluates_in_it(
    method: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    algo = {
        "dapg": ["--option", "episodes_per_iter=1", "--option", "bc_epochs=1"],
        "bcrl": ["--option", "n_envs=1", "--option", "episodes_per_env=1", "--option", "batch_size=3"],
    }[method]
    widths = {}
    for flag in ("--turn", "--no-turn"):
        run = tmp_path / flag
        assert main(["train", method, *TINY, "--demos", "1", *algo, flag, "--steps", "3", "--out", str(run)]) == 0
        widths[flag] = np.load(run / "seed_0" / "policy.npz")["w0"].shape[1]
        capsys.readouterr()
        assert main(["eval", "--policy", str(run / "seed_0" / "policy.npz"), "--trials", "1"]) == 0
        assert f"rl:{method} policy on flip" in (out := capsys.readouterr().out) and "\n1\t0\t0.0%\t" in out
    assert widths == {"--turn": 39, "--no-turn": 35}


def test_a_change_action_run_observes_the_goal_and_evaluates_in_its_space(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    algo = ["--option", "n_envs=1", "--option", "episodes_per_env=1", "--option", "batch_size=3"]
    run = tmp_path / "change"
    args = ["train", "bcrl", *TINY, "--demos", "1", *algo, "--turn", "--action", "change", "--steps", "3"]
    assert main([*args, "--out", str(run)]) == 0
    assert np.load(run / "seed_0" / "policy.npz")["w0"].shape[1] == 39 + 16
    assert json.loads((run / "config.json").read_text())["env"]["action"] == "change"
    capsys.readouterr()
    assert main(["eval", "--policy", str(run / "seed_0" / "policy.npz"), "--trials", "1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["settings"]["action"] == "change"
    assert main([*args, "--action", "delta", "--out", str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err
    assert "expected one of goal, change, got 'delta'" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "bad").exists()


def test_rl_errors_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", "dapg", "--steps", "3", "--out", str(tmp_path / "r")]) == 2
    assert "--task" in capsys.readouterr().err
    assert main(["train", "ppo", *TINY, "--data", str(tmp_path), "--steps", "3", "--out", str(tmp_path / "r")]) == 2
    assert "ppo learns from scratch" in capsys.readouterr().err
    assert main(["plot", "curves", str(tmp_path), "--out", str(tmp_path / "f.png")]) == 2
    assert "not a run folder" in capsys.readouterr().err
    assert main(["eval", "--policy", str(tmp_path / "none.npz"), "--trials", "2"]) == 2
    assert "none.npz: no such policy file" in capsys.readouterr().err
    for method, option, message in [
        ("dapg", "lambda1=fast", "dapg: option 'lambda1' must be a number, got 'fast'"),
        ("bcrl", "hidden=64", "bcrl: option 'hidden' must be a list of whole numbers, got 64"),
        ("ppo", "lr=0.1", "ppo has no option 'lr' (options: n_envs,"),
    ]:
        run = tmp_path / f"bad_{method}"
        assert main(["train", method, *TINY, "--option", option, "--steps", "3", "--out", str(run)]) == 2
        assert message in capsys.readouterr().err
        assert not run.exists()  # refused before the run folder is made


def test_bench_rl_quick(tmp_path: Path) -> None:
    docs = tmp_path / "benchmarks.md"
    assert main(["bench", "rl", "--quick", "--docs", str(docs)]) == 0
    text = docs.read_text()
    assert "flip joint-target env step (10 Hz, 30 control periods)" in text and "| sampler, 1 worker (serial) |" in text
    assert text.count("raw mj_step of the same states") == 2


def test_the_help_states_the_rl_defaults_of_the_configs() -> None:
    """dime train's help names the RL defaults as text (the CLI imports no RL code to build it): they are the
    configs' own (steps, action rate, horizons, evaluation, turn)."""
    import inspect

    from dime_cli.cli.learn import train
    from dime_cli.rl.env import HORIZONS, RLEnvConfig
    from dime_cli.rl.run import DEFAULT_STEPS, RunConfig

    helps = {name: p.default.help for name, p in inspect.signature(train).parameters.items()}
    run = RunConfig("dapg", RLEnvConfig(), steps=DEFAULT_STEPS, seeds=[0])  # the evaluation defaults
    assert f"(default {DEFAULT_STEPS};" in helps["steps"]
    assert f"default {RLEnvConfig().action_hz:g})" in helps["action_hz"]
    assert "default " + ", ".join(f"{t} {h:g}" for t, h in HORIZONS.items()) + "." in helps["horizon"]
    assert f"(default {run.eval_every})" in helps["eval_every"]
    assert f"(default {run.eval_episodes})" in helps["eval_episodes"]
    assert ("default off" in helps["turn"]) is (not RLEnvConfig().turn)
