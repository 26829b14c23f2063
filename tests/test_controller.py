"""The torque controller on the simulated hand: tracking, torque clamp, rate limit, gravity compensation."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from dime_cli.control.controller import ControllerConfig, HandController
from dime_cli.control.mujoco_backend import MujocoBackend
from dime_cli.hand.model import compile_spec, hand_spec, scene_spec


@pytest.fixture(scope="module")
def scene(hand):
    return compile_spec(scene_spec(hand))


def _backend(hand, model, q=None) -> MujocoBackend:
    backend = MujocoBackend(hand, model)
    backend.set_joint_positions(hand.home if q is None else q)
    return backend


def _collision_free_targets(hand, model, controller, n, seed=3):
    rng = np.random.default_rng(seed)
    data = mujoco.MjData(model)
    index = controller.ik.index
    out = []
    while len(out) < n:
        q = rng.uniform(controller.lower, controller.upper)
        # Stay near the home pose so the path there is collision-free too.
        q = hand.home + 0.5 * (q - hand.home)
        data.qpos[:] = 0
        data.qpos[index.qpos] = q
        mujoco.mj_forward(model, data)
        if data.ncon == 0:
            out.append(controller.ik.fingertips(q))
    return out


def test_reachable_targets_are_tracked_within_2mm(hand, scene) -> None:
    controller = HandController(hand)
    backend = _backend(hand, scene)
    for target in _collision_free_targets(hand, scene, controller, 4):
        controller.set_fingertip_targets(target, backend.read().q)
        for _ in range(450):  # 1.5 s at 300 Hz
            controller.step(backend)
        error = np.linalg.norm(backend.fingertips() - target, axis=1)
        assert error.max() < 2e-3, error


def test_torque_clamp_and_rate_limit_hold_under_a_step_input(hand, scene) -> None:
    controller = HandController(hand)
    backend = _backend(hand, scene)
    controller.hold(backend, seconds=0.1)
    far = np.where(hand.home > controller.lower + 0.5, controller.lower, controller.upper)
    controller.set_joint_targets(far)  # a jump across the whole range
    previous = controller.q_cmd.copy()
    max_step = controller.config.max_target_rate * backend.period
    for _ in range(60):
        state = backend.read()
        tau = controller.torque(state, backend.period)
        assert np.all(np.abs(tau) <= hand.torque_limit + 1e-12)
        assert np.all(np.abs(controller.q_cmd - previous) <= max_step + 1e-12)
        previous = controller.q_cmd.copy()
        backend.apply(tau)
        backend.wait()
    # The step saturates the torque somewhere: the clamp was exercised, not idle.
    unclamped = controller.kp * (far - backend.read().q)
    assert np.any(np.abs(unclamped) > hand.torque_limit)


def test_velocity_limit_brakes_a_fast_joint(hand) -> None:
    controller = HandController(hand)
    q = hand.home.copy()
    from dime_cli.control.backend import JointState

    dq = np.zeros(16)
    dq[1] = 2 * hand.velocity_limit[1]
    controller.set_joint_targets(q + 0.3)  # PD alone would push joint 1 further along +dq
    tau = controller.torque(JointState(q=q, dq=dq, tau=np.zeros(16), stamp=0.0), 1 / 300)
    g = controller.gravity(q)
    assert tau[1] - g[1] < 0  # only braking torque against the motion


def _hold_without_pd(hand, gravity_compensation: bool) -> float:
    model = compile_spec(hand_spec(hand))
    config = ControllerConfig(kp_scale=0.0, kd_scale=0.0, gravity_compensation=gravity_compensation)
    controller = HandController(hand, config)
    backend = _backend(hand, model)
    start = backend.read().q
    controller.hold(backend, seconds=1.0)
    return float(np.abs(backend.read().q - start).max())


def test_gravity_compensation_holds_a_posture_with_zero_pd_gain(hand) -> None:
    drift_with = _hold_without_pd(hand, gravity_compensation=True)
    drift_without = _hold_without_pd(hand, gravity_compensation=False)
    assert drift_with < 2e-3
    assert drift_without > 10 * drift_with  # the compensation is doing the work


def test_stop_zeroes_torques(hand, scene) -> None:
    controller = HandController(hand)
    backend = _backend(hand, scene)
    controller.set_joint_targets(controller.upper)
    controller.step(backend)
    backend.stop()
    backend.apply(np.ones(16))
    assert np.all(backend.read().tau == 0.0)
