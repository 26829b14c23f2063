"""The scripted operators solve their tasks and write real MCAP episodes that the learners read back."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from dime_cli.episodes import schema as S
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


@pytest.mark.parametrize("goal_deg", [92.0, 148.0])
def test_spin_operator_stops_at_the_goal_the_state_tells(goal_deg: float) -> None:
    # The gait is not told the goal: it reads it from the observed vector (through the tracker's noise), so the
    # ends of the drawn range work as the middle does.
    options = {"target_angle_deg": goal_deg, "target_noise_deg": 0.0}
    result = evaluate(ScriptedPolicy("spin", 30.0), "spin", 2, 0, options, action_hz=30.0)
    assert result.successes == 2, result.to_dict()
    assert all(abs(t.angle_deg - goal_deg) <= 5.0 for t in result.trials)


def test_spin_gait_survives_5hz_actions_streamed_linearly() -> None:
    # How the learners act (5 Hz, targets streamed at 30 Hz between actions): the gait's corners lie on the 5 Hz
    # grid, so 5 Hz samples of it are the same path. (The earlier sweeping gait scored 0/5 here.)
    result = evaluate(ScriptedPolicy("spin", 5.0), "spin", trials=2, seed=0, action_hz=5.0)
    assert result.successes == 2, result.to_dict()


def _spin_observation(knob_deg: float, turned_deg: float = 0.0, goal_deg: float = 120.0) -> Observation:
    """The state of a knob at ``knob_deg`` that has turned ``turned_deg`` of its ``goal_deg`` since the reset: the
    hub plus the vector from the marked prong's goal point to its tip (``SpinTask.object_position``)."""
    tips = np.array([[0.116, -0.054, 0.06], [0.118, 0.0, 0.06], [0.116, 0.054, 0.06], [-0.043, -0.092, 0.106]])
    a, g = np.radians(knob_deg), np.radians(knob_deg - turned_deg + goal_deg)
    arm = 0.045 * np.array([np.cos(a) - np.cos(g), np.sin(a) - np.sin(g)])
    return Observation(np.r_[tips.ravel(), 0.08 + arm[0], arm[1], 0.115], "spin")


def _hub_angle(p: np.ndarray) -> float:
    return float(np.degrees(np.arctan2(p[1], p[0] - 0.08)) % 360.0)


def test_spin_gait_is_straight_between_knots_on_the_5hz_grid() -> None:
    obs = _spin_observation(30.0)
    fast, slow = ScriptedPolicy("spin", 30.0), ScriptedPolicy("spin", 5.0)
    at30 = np.array([fast.act(obs) for _ in range(121)])
    at5 = np.array([slow.act(obs) for _ in range(21)])
    np.testing.assert_allclose(at30[::6], at5, atol=1e-12)
    between = at5[:-1, None] + (at5[1:] - at5[:-1])[:, None] * (np.arange(6) / 6.0)[None, :, None, None]
    np.testing.assert_allclose(at30[:-1].reshape(20, 6, 4, 3), between, atol=1e-9)
    assert np.ptp(at5[:, 1, 2]) > 0.03 and np.ptp(at5[:, [0, 2, 3]], axis=0).max() == 0.0  # only the middle moves


@pytest.mark.parametrize("knob_deg", [0.0, 40.0, 80.0, 115.0])
def test_spin_gait_rises_behind_the_peg_it_pushes(knob_deg: float) -> None:
    defaults = gait_defaults("spin")
    policy = ScriptedPolicy("spin", 5.0)
    middle = np.array([policy.act(_spin_observation(knob_deg))[1] for _ in range(12)])
    high = np.flatnonzero(middle[:, 2] > 0.09)
    high = high[: np.argmax(np.diff(np.r_[high, 99]) > 1) + 1]  # the first stroke
    rise = _hub_angle(middle[high[0]])
    pegs = (knob_deg + np.array([0.0, 120.0, 240.0])) % 360.0
    ahead = np.min((pegs - rise) % 360.0)  # the first peg counter-clockwise of the rise point
    assert ahead == pytest.approx(defaults["behind_deg"], abs=1e-6)
    assert defaults["rise_from_deg"] <= rise < defaults["rise_from_deg"] + 120.0
    angles = [_hub_angle(p) for p in middle[high]]
    assert np.all(np.diff(angles) > 0) and angles[-1] == pytest.approx(defaults["end_deg"])  # pushes on to the end
    assert np.all(np.diff(angles) <= defaults["push_step_deg"] + 1e-9)
    assert middle[high[-1] + 1, 2] < 0.07  # then drops back under the pegs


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
    assert ep.meta["robot_image_quality"] == "full" == demo.image_quality


def test_the_robot_images_look_is_recorded_and_one_look_is_learned(tmp_path: Path) -> None:
    config = ScriptedRecordConfig(robot_image_size=32, joint_state_hz=30)
    (flat,) = record_scripted("flip", 1, tmp_path / "flat", seed=2, config=replace(config, robot_image_quality="flat"))
    (full,) = record_scripted("flip", 1, tmp_path / "full", seed=2, config=config)
    a, b = load_demonstrations(flat.path, "flip"), load_demonstrations(full.path, "flip")
    assert (a.image_quality, b.image_quality) == ("flat", "full")
    # The look is the renderer's alone: the same transitions, other pixels.
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.actions, b.actions)
    assert a.images is not None and b.images is not None and np.abs(a.images.astype(int) - b.images).max() > 40
    (tmp_path / "both").mkdir()
    for look, summary in (("flat", flat), ("full", full)):  # both may have been named in the same second
        summary.path.rename(tmp_path / "both" / f"{look}-{summary.path.name}")
    with pytest.raises(DimeError, match=r"robot images of several looks \(flat, full: robot_image_quality\)"):
        load_demonstrations(tmp_path / "both", "flip")
    assert load_demonstrations(tmp_path / "both", "flip", images=False).n_episodes == 2  # a state learner reads both
    with pytest.raises(ConfigError, match=r"^robot_image_quality: expected one of full, smooth, flat, got 'shiny'$"):
        replace(config, robot_image_quality="shiny")


def test_record_scripted_past_the_success_and_lean(tmp_path: Path) -> None:
    base = ScriptedRecordConfig(joint_state_hz=30, robot_image_size=32)
    (full,) = record_scripted("spin", 1, tmp_path / "full", seed=3, config=base)
    (lean,) = record_scripted(
        "spin", 1, tmp_path / "lean", seed=3, config=replace(base, state_hz=5, tf_hz=0, joint_state_hz=5)
    )
    (after,) = record_scripted("spin", 1, tmp_path / "after", seed=3, config=replace(base, after_success_s=1.0))
    a, b, c = Episode(full.path), Episode(lean.path), Episode(after.path)
    # fingertips, object and status at 5 Hz, no /tf: the 5 Hz transitions the learners read do not change
    ta, tb = a.transitions(), b.transitions()
    np.testing.assert_array_equal(ta.states, tb.states)
    np.testing.assert_array_equal(ta.actions, tb.actions)
    assert b.counts.get(S.TF, 0) == 0 < a.counts[S.TF] and b.counts[S.TIPS] * 4 < a.counts[S.TIPS]
    assert b.counts[S.JOINT_STATES] * 4 < a.counts[S.JOINT_STATES] and b.path.stat().st_size < a.path.stat().st_size
    # carrying on for 1 s after the success: the same start, then the transitions that follow the success
    success_at = float(c.outcome["success_time_s"])
    # (success_time_s is stored rounded to the millisecond, hence the 1 ms)
    assert c.success and float(c.outcome["duration_s"]) >= success_at + 1.0 - 1e-3
    assert success_at == pytest.approx(float(a.outcome["duration_s"]), abs=0.04)
    tc = c.transitions(raw=True)
    n = len(a.transitions(raw=True).states) - 1
    assert len(tc.states) >= n + 5
    np.testing.assert_array_equal(tc.states[:n], a.transitions(raw=True).states[:n])


def test_scripted_policy_file_and_errors(tmp_path: Path) -> None:
    policy = ScriptedPolicy("spin", 30.0, {"push_step_deg": 30.0})
    policy.save(tmp_path / "s.npz")
    loaded = load_policy(tmp_path / "s.npz")
    assert isinstance(loaded, ScriptedPolicy) and loaded.params == {"push_step_deg": 30.0}
    with pytest.raises(DimeError, match="trained for task 'spin' and refuses observations of task 'rotate'"):
        loaded.act(Observation(np.zeros(15), "rotate"))
    with pytest.raises(ConfigError, match=r"^unknown gait 'juggle' \(gaits: flip, spin, rotate\)$"):
        ScriptedPolicy("juggle")
    assert gait_defaults("rotate")["period"] == 1.6
    # Checked when the policy is made (not at its first action, in a worker process), against the gait's fields.
    with pytest.raises(ConfigError, match=r"^the spin gait has no option 'period' \(options: "):
        ScriptedPolicy("spin", 30.0, {"period": 2.0})
    with pytest.raises(ConfigError, match=r"^the rotate gait: option 'thumb_offset_odd' must be a number or null, "):
        ScriptedPolicy("rotate", 30.0, {"thumb_offset_odd": "wide"})
    assert ScriptedPolicy("rotate", 30.0, {"direction": -1.0, "thumb_offset_odd": None}).params == {
        "direction": -1,
        "thumb_offset_odd": None,
    }


@pytest.mark.parametrize(
    ("turned_deg", "goal_deg", "final"), [(0.0, 120.0, False), (90.0, 120.0, True), (60.0, 95.0, True)]
)
def test_spin_gait_stops_the_knob_at_its_goal_with_a_lower_stroke(
    turned_deg: float, goal_deg: float, final: bool
) -> None:
    # The knob at 100 degrees (pegs at 100, 220, 340): the stroke rises behind the peg at 220. 120 degrees short of
    # the goal it pushes on to the end of reach; 30 or 35 degrees short it stops lead_deg before the peg meets the
    # goal, and runs lower on the pegs, so a nearest neighbour tells the two apart. The gait reads the goal (each
    # reset draws its own) from the first observation's vector.
    d = gait_defaults("spin")
    policy = ScriptedPolicy("spin", 5.0)
    policy.act(_spin_observation(100.0 - turned_deg, 0.0, goal_deg))  # the first observation, at the reset
    middle = np.array([policy.act(_spin_observation(100.0, turned_deg, goal_deg))[1] for _ in range(14)])
    up = np.flatnonzero(middle[:, 2] > 0.08)
    high = middle[up[: np.argmax(np.diff(np.r_[up, 99]) > 1) + 1]]  # the first stroke
    assert _hub_angle(high[0]) == pytest.approx(220.0 - d["behind_deg"])
    end = 220.0 + (goal_deg - turned_deg) - d["lead_deg"] if final else d["end_deg"]
    assert _hub_angle(high[-1]) == pytest.approx(end)
    np.testing.assert_allclose(high[:, 2], d["push_z"] - (d["final_drop"] if final else 0.0))
