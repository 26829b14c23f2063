"""The CAN backend's safety layers: torque clamp, soft joint limits, target watchdog, stall detection."""

from __future__ import annotations

import numpy as np
import pytest

from dime_cli.can.safety import StallDetector, TargetWatchdog, TorqueGuard

LIMIT = np.array([0.3, 0.5])
LOWER, UPPER = np.array([-0.4, 0.0]), np.array([0.4, 1.5])


def test_torque_guard_clamps_per_joint() -> None:
    guard = TorqueGuard(LIMIT, LOWER, UPPER, stiffness=2.0)
    np.testing.assert_allclose(guard(np.array([1.0, -2.0]), np.zeros(2) + 0.1), [0.3, -0.5])
    assert guard.clamped == 1
    np.testing.assert_allclose(guard(np.array([0.1, -0.2]), np.array([0.0, 0.5])), [0.1, -0.2])
    assert guard.clamped == 1 and guard.soft_limit_hits == 0


def test_torque_guard_zeroes_outward_torque_past_a_soft_limit_and_pulls_back() -> None:
    guard = TorqueGuard(LIMIT, LOWER, UPPER, stiffness=2.0)
    # joint 0 is 0.05 rad past its upper soft limit and pushed further out: outward torque dropped, spring back
    out = guard(np.array([0.2, 0.1]), np.array([0.45, 0.5]))
    np.testing.assert_allclose(out, [-0.1, 0.1])
    # torque that already points back inside is kept (plus the spring)
    np.testing.assert_allclose(guard(np.array([-0.05, 0.0]), np.array([0.45, 0.5])), [-0.15, 0.0])
    # below the lower limit: mirror image; joint 1 at -0.1 with torque pushing down
    np.testing.assert_allclose(guard(np.array([0.0, -0.3]), np.array([0.0, -0.1])), [0.0, 0.2])
    assert guard.soft_limit_hits == 3


def test_torque_guard_spring_is_clamped_too() -> None:
    guard = TorqueGuard(LIMIT, LOWER, UPPER, stiffness=100.0)
    np.testing.assert_allclose(guard(np.zeros(2), np.array([1.0, 0.5])), [-0.3, 0.0])


def test_torque_guard_rejects_empty_limits() -> None:
    with pytest.raises(ValueError, match="lower >= upper"):
        TorqueGuard(LIMIT, UPPER, LOWER, 1.0)


def test_target_watchdog_fires_once_per_silence() -> None:
    now = [0.0]
    fired = []
    dog = TargetWatchdog(0.5, lambda: fired.append(now[0]), clock=lambda: now[0])
    assert not dog.poll()  # not armed before the first target
    dog.feed()
    now[0] = 0.4
    assert not dog.poll()
    now[0] = 0.6
    assert dog.poll() and fired == [0.6]
    now[0] = 5.0
    assert not dog.poll() and dog.expirations == 1  # once per silence
    dog.feed()
    now[0] = 5.6
    assert dog.poll() and dog.expirations == 2


def test_stall_detector_needs_large_torque_and_no_motion_for_long_enough() -> None:
    det = StallDetector(("a", "b"), LIMIT, fraction=0.6, speed=0.05, seconds=0.1)
    tau = np.array([0.25, 0.25])  # a: 83% of its limit, b: 50%
    dq = np.array([0.0, 0.0])
    new = [det.update(tau, dq, 0.03) for _ in range(3)]
    assert new == [[], [], []] and det.stalled_names == []  # 0.09 s: not yet
    assert det.update(tau, dq, 0.03) == ["a"]
    assert det.stalled_names == ["a"] and det.events == 1
    assert det.update(tau, np.array([0.2, 0.0]), 0.02) == []  # a moves again: cleared
    assert det.stalled_names == []
