"""Evaluation: Wilson intervals, seeded trials, a policy of another task refused before anything runs."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from dime_cli.errors import DimeError
from dime_cli.learn.benchmark import DATA_DIR
from dime_cli.learn.dataset import load_demonstrations
from dime_cli.learn.evaluate import VIDEO_AFTER_S, VIDEO_FPS, VIDEO_SIZE, evaluate, wilson_interval
from dime_cli.learn.policy import Observation, Policy
from dime_cli.learn.rollout import SimConfig, TaskSim
from dime_cli.learn.train import train_policy


def test_wilson_interval() -> None:
    lo, hi = wilson_interval(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-4) and hi == pytest.approx(0.9433, abs=1e-4)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == pytest.approx(1.0)


def test_inn_on_bundled_flip_and_task_refusal(tmp_path: Path) -> None:
    demo = load_demonstrations(DATA_DIR / "flip", "flip", images=False)
    policy = train_policy("inn", demo)
    result = evaluate(policy, "flip", trials=2, seed=0, options={"time_limit": 4.0}, video=tmp_path / "flip.mp4")
    assert len(result.trials) == 2 and [t.seed for t in result.trials] == [0, 1]
    assert (tmp_path / "flip.mp4").stat().st_size > 1000
    # The video is at the camera rate, 4:3, and goes on VIDEO_AFTER_S past the first trial's outcome.
    capture = cv2.VideoCapture(str(tmp_path / "flip.mp4"))
    frames, width, height = (int(capture.get(p)) for p in (cv2.CAP_PROP_FRAME_COUNT, 3, 4))
    capture.release()
    assert (width, height) == VIDEO_SIZE
    expected = (result.trials[0].time + VIDEO_AFTER_S) * VIDEO_FPS
    assert abs(frames - expected) <= 0.2 * VIDEO_FPS + 1, (frames, expected)
    # Filming changes nothing about the outcome.
    unfilmed = evaluate(policy, "flip", trials=1, seed=0, options={"time_limit": 4.0})
    assert unfilmed.trials[0] == result.trials[0]
    d = result.to_dict()
    assert d["trials"] == 2 and 0 <= d["wilson95"][0] <= d["success_rate"] <= d["wilson95"][1]
    with pytest.raises(DimeError, match="trained for task 'flip' and refuses observations of task 'spin'"):
        evaluate(policy, "spin", trials=1)


class _Watcher(Policy):
    """Holds the fingertips where they are and keeps every robot image it is shown."""

    kind = "watcher"

    def __init__(self, look: str) -> None:
        self.task, self.look, self.images = "rotate", look, []

    @property
    def image_size(self) -> int:
        return 32

    @property
    def image_quality(self) -> str:
        return self.look

    def reset(self) -> None:
        pass

    def act(self, observation: Observation) -> np.ndarray:
        self.images.append(observation.image)
        return observation.fingertips

    def save(self, path: Path) -> None:
        raise NotImplementedError

    @classmethod
    def load(cls, path: Path) -> Policy:
        raise NotImplementedError


@pytest.mark.parametrize("look", ["flat", "full"])
def test_evaluation_renders_the_look_the_policy_was_trained_on(look: str) -> None:
    watcher = _Watcher(look)
    evaluate(watcher, "rotate", trials=1, seed=4, options={"time_limit": 0.4})
    sim = TaskSim("rotate", config=SimConfig(image_size=32, image_quality=look))
    try:
        first = sim.reset(4).image
        assert first is not None
        np.testing.assert_array_equal(watcher.images[0], first)
        other = "full" if look == "flat" else "flat"
        assert np.abs(sim.render(32, quality=other).astype(int) - first).max() > 40
    finally:
        sim.close()
