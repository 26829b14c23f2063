"""TaskSim: seeded resets repeat, targets stream linearly between actions, images render at the asked size."""

from __future__ import annotations

import numpy as np

from dime_cli.learn.rollout import SimConfig, TaskSim


def test_reset_repeats_and_streaming_is_linear() -> None:
    sim = TaskSim("rotate", config=SimConfig(action_hz=5.0, stream_hz=30.0, image_size=24))
    a = sim.reset(7)
    b = sim.reset(7)
    np.testing.assert_array_equal(a.state, b.state)
    assert a.image is not None and a.image.shape == (24, 24, 3)
    first = b.fingertips.copy()
    second = first + np.array([0.0, 0.0, 0.01])
    sim.step(first)
    seen: list[np.ndarray] = []
    sim.state_hooks.append(lambda state: seen.append(sim.controller.fingertip_targets.copy()))
    sim.step(second)
    distinct = np.unique(np.round([s[0, 2] for s in seen], 9))
    assert len(seen) == 60 and len(distinct) == 6  # 6 IK updates at 30 Hz within one 5 Hz action
    np.testing.assert_allclose(np.diff(distinct), 0.01 / 6, atol=1e-9)
    np.testing.assert_allclose(seen[-1], second)
    sim.close()


def test_hold_without_streaming() -> None:
    sim = TaskSim("flip", config=SimConfig(action_hz=5.0, stream_hz=0.0))
    obs = sim.reset(0)
    seen: list[np.ndarray] = []
    sim.state_hooks.append(lambda state: seen.append(sim.controller.fingertip_targets.copy()))
    sim.step(obs.fingertips)
    sim.step(obs.fingertips + 0.005)
    assert len({round(float(s[0, 0]), 9) for s in seen[60:]}) == 1


def test_stop_on_done_ends_the_step_at_the_success_or_runs_on() -> None:
    options = {"target_angle_deg": 3.0, "target_noise_deg": 0.0, "tolerance_deg": 1.0, "hold_s": 0.0}
    sim = TaskSim("spin", options, SimConfig(action_hz=5.0))
    obs = sim.reset(0)
    seen: list[float] = []
    sim.state_hooks.append(lambda state: seen.append(state.stamp))
    sim.data.qpos[sim.task.hinge_qpos] += 0.05  # the knob turned by 2.9 degrees: the 3 +- 1 degree goal is met
    assert sim.step(obs.fingertips).success and len(seen) == 1  # the step ends at the first control period
    assert sim.step(obs.fingertips, stop_on_done=False).success and len(seen) == 1 + 60  # the whole 0.2 s
    sim.close()
