"""dime eval's request: which files are RL policies, a core install (no learn extra) evaluates every non-RL policy,
and an RL file there is a one-line hint."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

from dime_cli.evaluation import EvalRequest, evaluate_request
from dime_cli.learn.policy import save_npz

REPO = Path(__file__).resolve().parents[1]


def test_the_kind_is_read_from_the_file(tmp_path: Path) -> None:
    save_npz(tmp_path / "inn.npz", "inn", "flip", {}, {"x": np.zeros(1)})
    save_npz(tmp_path / "rl.npz", "rl", "flip", {"env": {"task": "flip"}}, {"log_std": np.zeros(16)})
    assert EvalRequest(str(tmp_path / "rl.npz")).is_rl
    assert not any(EvalRequest(p).is_rl for p in (str(tmp_path / "inn.npz"), "scripted", "hold", "replay"))


def test_a_request_runs_the_policy_it_names_on_its_task_and_seeds() -> None:
    result = evaluate_request(EvalRequest("hold", task="rotate90", trials=2, seed=5, task_options={"time_limit": 1}))
    assert (result.policy, result.task, [t.seed for t in result.trials]) == ("hold", "rotate", [5, 6])
    assert result.task_options["time_limit"] == 1 and result.successes == 0


def test_a_core_install_evaluates_the_scripted_operator_and_baselines_and_names_the_extra_an_rl_file_needs(
    tmp_path: Path,
) -> None:
    # torch, gymnasium, stable-baselines3 and matplotlib unimportable, as after 'pip install dime-cli' without extras
    save_npz(tmp_path / "rl.npz", "rl", "flip", {"env": {"task": "flip"}}, {"log_std": np.zeros(16)})
    code = f"""
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('torch', 'gymnasium', 'stable_baselines3', 'matplotlib'):
            raise ImportError(name)
sys.meta_path.insert(0, Block())
from dime_cli.cli import main
for policy in ('scripted', 'hold', 'replay'):  # INN files: tests/test_learn_cli.py
    assert main(['eval', '--policy', policy, '--task', 'flip', '--trials', '1', '--json']) == 0, policy
sys.exit(main(['eval', '--policy', {str(tmp_path / "rl.npz")!r}, '--trials', '1']))
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=300)
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().splitlines()[-1] == (
        "error: gymnasium is not installed; install the learn extra: pip install 'dime-cli[learn]'"
    )
