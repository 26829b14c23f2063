"""The scripted operators solve their tasks and write real MCAP episodes that the learners read back."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dime_cli.episodes.reader import Episode
from dime_cli.errors import ConfigError, DimeError
from dime_cli.learn.dataset import load_demonstrations
from dime_cli.learn.evaluate import evaluate
from dime_cli.learn.policy import Observation, load_policy
from dime_cli.learn.record import ScriptedRecordConfig, record_scripted
from dime_cli.learn.scripted import ScriptedPolicy, gait_defaults


@pytest.mark.parametrize("task", ["flip", "spin"])
def test_scripted_operator_succeeds(task: str) -> None:
    result = evaluate(ScriptedPolicy(task, 30.0), task, trials=2, seed=0, action_hz=30.0)
    assert result.successes == 2, result.to_dict()


def test_scripted_rotate_turns_the_cube() -> None:
    # 6 s of the gait turn the cube by tens of degrees (a full 90 degrees takes ~10 s; see docs/learning.md).
    result = evaluate(ScriptedPolicy("rotate", 30.0), "rotate", trials=1, seed=0, action_hz=30.0,
                      options={"time_limit": 6.0})
    assert result.trials[0].angle_deg > 20.0 and result.trials[0].outcome != "dropped"


def test_record_scripted_writes_episodes_the_learners_read(tmp_path: Path) -> None:
    config = ScriptedRecordConfig(joint_state_hz=30, robot_image_size=48)
    summaries = record_scripted("flip", 2, tmp_path, seed=5, config=config)
    assert [s.status for s in summaries] == ["success", "success"]
    files = sorted(tmp_path.glob("*.mcap"))
    assert len(files) == 2
    ep = Episode(files[0])
    assert ep.meta["operator"] == "scripted" and ep.meta["task"] == "flip" and ep.meta["seed"] == "5"
    assert ep.success is True
    demo = load_demonstrations(tmp_path, "flip")
    assert demo.n_episodes == 2 and demo.images is not None and demo.images.shape[1:] == (48, 48, 3)
    tr = ep.transitions()
    np.testing.assert_allclose(demo.states[: len(tr)], tr.states)


def test_scripted_policy_file_and_errors(tmp_path: Path) -> None:
    policy = ScriptedPolicy("spin", 30.0, {"period": 2.0})
    policy.save(tmp_path / "s.npz")
    loaded = load_policy(tmp_path / "s.npz")
    assert isinstance(loaded, ScriptedPolicy) and loaded.params == {"period": 2.0}
    with pytest.raises(DimeError, match="trained for task 'spin' and refuses observations of task 'rotate'"):
        loaded.act(Observation(np.zeros(15), "rotate"))
    with pytest.raises(ConfigError, match="no scripted operator for task 'juggle'"):
        ScriptedPolicy("juggle")
    assert gait_defaults("rotate")["period"] == 1.6
