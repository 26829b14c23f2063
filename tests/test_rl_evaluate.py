"""dime eval's RL side: the baselines act as they should, and only rl files are taken as RL policies."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dime_cli.errors import DimeError
from dime_cli.learn.policy import save_npz
from dime_cli.rl.arrays import numpy_mean
from dime_cli.rl.env import OBS_DIM
from dime_cli.rl.evaluate import baseline_arrays, evaluate_rl, is_rl_policy


def test_baselines() -> None:
    obs = np.random.default_rng(0).normal(size=(3, OBS_DIM))
    for name in ("hold", "random"):
        np.testing.assert_array_equal(numpy_mean(baseline_arrays(name), obs), 0.0)
    assert np.exp(baseline_arrays("hold")["log_std"]).max() < 1e-12 and baseline_arrays("random")["log_std"].max() == 0
    result = evaluate_rl("hold", "flip", 1, env_overrides={"horizon_s": 0.3})
    assert result.policy == "hold" and result.trials[0].outcome == "timeout"
    with pytest.raises(DimeError, match="unknown baseline"):
        baseline_arrays("scripted")
    with pytest.raises(DimeError, match="needs a task"):
        evaluate_rl("random", None, 1)


def test_only_rl_files_are_rl_policies(tmp_path: Path) -> None:
    save_npz(tmp_path / "inn.npz", "inn", "flip", {}, {"x": np.zeros(1)})
    save_npz(tmp_path / "rl.npz", "rl", "flip", {"env": {"task": "flip"}}, {"log_std": np.zeros(16)})
    assert not is_rl_policy(tmp_path / "inn.npz") and is_rl_policy(tmp_path / "rl.npz")
