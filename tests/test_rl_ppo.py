"""PPO and BCRL on Stable-Baselines3: the exported actor is SB3's, BC moves it to the demos, --resume is exact."""

from __future__ import annotations

import csv
import tempfile
from pathlib import Path

import numpy as np
import pytest

from dime_cli.rl.arrays import numpy_mean
from dime_cli.rl.env import OBS_DIM, RLEnvConfig
from dime_cli.rl.ppo import PPOConfig, _vec_env, bc_init, sb3_arrays
from dime_cli.rl.run import RunConfig, train_run

TINY = RLEnvConfig(task="flip", horizon_s=0.3)
ALGO = {"n_envs": 2, "episodes_per_env": 1, "n_epochs": 2, "batch_size": 6, "bc_epochs": 2}


def test_the_exported_actor_is_sb3s_mean_and_bc_fits_it() -> None:
    from stable_baselines3 import PPO

    vec = _vec_env(TINY, 1, 0, 1)
    try:
        model = PPO("MlpPolicy", vec, n_steps=3, batch_size=3, seed=0, device="cpu")
        obs = np.random.default_rng(0).normal(size=(5, OBS_DIM)).astype(np.float32)
        target = np.clip(np.random.default_rng(1).normal(size=(5, 16)), -0.5, 0.5)
        loss0 = float(((numpy_mean(sb3_arrays(model), obs) - target) ** 2).mean())
        loss = bc_init(model, obs, target, PPOConfig(bc_epochs=200, bc_batch_size=5), 0)
        assert loss < 0.1 * loss0
        sb3_mean, _ = model.predict(obs, deterministic=True)
        np.testing.assert_allclose(numpy_mean(sb3_arrays(model), obs), np.clip(sb3_mean, -1, 1), atol=1e-4)
        np.testing.assert_allclose(sb3_arrays(model)["log_std"], -1.0)
    finally:
        vec.close()


def test_the_noise_schedule() -> None:
    c = PPOConfig(final_log_std=-2.0, anneal_steps=100)
    assert [c.log_std_at(n, "bcrl") for n in (0, 50, 100, 500)] == [-1.0, -1.5, -2.0, -2.0]
    assert c.log_std_at(0, "ppo") == 0.0 and PPOConfig().log_std_at(50, "bcrl") is None


@pytest.mark.parametrize("schedule", [{}, {"final_log_std": -2.0, "anneal_steps": 12}])
def test_resume_continues_a_bcrl_run_bit_for_bit(
    schedule: dict[str, float], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    temp = tmp_path / "temp"
    temp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temp))  # where SB3's default logger makes its folders

    def config(steps: int) -> RunConfig:
        return RunConfig("bcrl", TINY, steps=steps, seeds=[0], eval_episodes=1, algo=ALGO | schedule)

    train_run(config(18), tmp_path / "whole")
    train_run(config(6), tmp_path / "split")
    train_run(config(18), tmp_path / "split", resume=True)

    def rows(run: str) -> list[dict[str, str]]:
        with open(tmp_path / run / "seed_0" / "progress.csv", newline="") as fh:
            return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in csv.DictReader(fh)]

    assert rows("whole") == rows("split") and len(rows("whole")) == 4
    a, b = (np.load(tmp_path / r / "seed_0" / "policy.npz") for r in ("whole", "split"))
    assert all(np.array_equal(a[k], b[k]) for k in a.files)
    if schedule:  # the third iteration ran with the schedule's value at 12 steps, and PPO did not train it
        np.testing.assert_allclose(a["log_std"], -2.0)
    else:
        assert np.abs(a["log_std"] + 1.0).max() > 1e-6  # learned: PPO moved it from the BC start's -1
    assert not list(temp.glob("SB3-*"))  # no SB3-<date> log folder left behind
