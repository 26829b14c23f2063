"""dime eval's RL side: the baselines act as they should, filmed trials are the unfilmed ones, and only rl files are
taken as RL policies."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

from dime_cli.errors import DimeError
from dime_cli.evaluation import EvalRequest, evaluate_request
from dime_cli.learn.policy import save_npz
from dime_cli.rl.arrays import numpy_mean
from dime_cli.rl.env import ACTION_DIM, OBS_DIM, RLEnvConfig
from dime_cli.rl.evaluate import baseline_arrays, evaluate_rl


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
    assert not EvalRequest(str(tmp_path / "inn.npz")).is_rl and EvalRequest(str(tmp_path / "rl.npz")).is_rl
    assert not EvalRequest("scripted").is_rl


def test_filmed_trials_are_the_trials_a_runner_gives(tmp_path: Path) -> None:
    import cv2

    short = {"horizon_s": 0.5}
    video = tmp_path / "clips" / "random.mp4"
    filmed = evaluate_rl("random", "flip", 2, seed=3, env_overrides=short, video=video, video_size=(96, 72))
    plain = evaluate_rl("random", "flip", 2, seed=3, env_overrides=short)
    assert filmed.trials == plain.trials and [t.seed for t in filmed.trials] == [3, 4]
    cap = cv2.VideoCapture(str(video))
    frames = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    ok, frame = cap.read()
    cap.release()
    # the first trial only (video_trials = 1): 0.5 s and 0.6 s past it at 30 fps
    assert ok and frame.shape[:2] == (72, 96) and 25 <= frames <= 40


def test_ctrl_c_keeps_the_trials_that_finished() -> None:
    def stop_after_two(i: int, trial: object) -> None:
        if i == 1:
            raise KeyboardInterrupt

    result = evaluate_rl("hold", "flip", 4, seed=2, progress=stop_after_two, env_overrides={"horizon_s": 0.3})
    assert result.interrupted and [t.seed for t in result.trials] == [2, 3]


def test_sampled_evaluation_draws_from_the_policy(tmp_path: Path) -> None:
    # mean 0 (the hold posture), std 1: its draws are the random baseline's, trial for trial
    arrays = {"w0": np.zeros((ACTION_DIM, OBS_DIM)), "b0": np.zeros(ACTION_DIM), "log_std": np.zeros(ACTION_DIM)}
    path = tmp_path / "policy.npz"
    save_npz(path, "rl", "flip", {"method": "dapg", "env": asdict(RLEnvConfig(task="flip"))}, arrays)
    short = {"horizon_s": 0.3}
    drawn = evaluate_rl(path, None, 2, seed=5, env_overrides=short, sample=True)
    mean = evaluate_rl(path, None, 2, seed=5, env_overrides=short)
    random = evaluate_rl("random", "flip", 2, seed=5, env_overrides=short)
    assert drawn.trials == random.trials and drawn.settings["sampled"] and not mean.settings["sampled"]
    assert all(abs(d.angle_deg - m.angle_deg) > 1e-6 for d, m in zip(drawn.trials, mean.trials, strict=True))
    with pytest.raises(DimeError, match="--sample: only an RL policy file"):
        evaluate_request(EvalRequest("hold", task="flip", trials=1, sample=True))
