"""Fingertip IK: reachable targets are reached, unreachable ones give a finite pose inside the joint limits."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from dime_cli.control.ik import FingertipIK


@pytest.fixture(scope="module")
def ik(hand) -> FingertipIK:
    return FingertipIK(hand)


def test_fk_matches_home_layout(ik: FingertipIK, hand) -> None:
    tips = ik.fingertips(hand.home)
    assert tips.shape == (4, 3)
    assert np.all(np.isfinite(tips))
    assert tips[1, 0] > 0.1 and abs(tips[1, 1]) < 1e-3  # middle finger straight ahead


def test_reachable_targets_are_reached_within_a_millimetre(ik: FingertipIK) -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        q_true = rng.uniform(ik.lower, ik.upper)
        target = ik.fingertips(q_true)
        seed = np.clip(q_true + rng.normal(0.0, 0.1, q_true.shape), ik.lower, ik.upper)
        result = ik.solve(target, seed)
        assert result.error < 1e-3
        assert np.linalg.norm(ik.fingertips(result.q) - target, axis=1).max() < 1e-3


def test_solve_at_the_current_pose_takes_no_iteration(ik: FingertipIK, hand) -> None:
    result = ik.solve(ik.fingertips(hand.home), hand.home)
    assert result.iterations == 0 and result.error < 1e-9


@pytest.mark.parametrize("scale", [0.0, 3.0, 10.0])
def test_unreachable_targets_stay_in_joint_limits(ik: FingertipIK, hand, scale: float) -> None:
    target = ik.fingertips(hand.home) * scale + np.array([0.0, 0.0, 0.2]) * (scale > 1)
    result = ik.solve(target, hand.home)
    assert np.all(np.isfinite(result.q))
    assert np.all(result.q >= ik.lower - 1e-12) and np.all(result.q <= ik.upper + 1e-12)
    # The closest reachable pose is closer than where it started.
    start = np.linalg.norm(ik.fingertips(hand.home) - target, axis=1)
    assert np.all(result.errors <= start + 1e-9)


def test_bad_target_shape_is_rejected(ik: FingertipIK, hand) -> None:
    with pytest.raises(ValueError, match=r"finite \(4, 3\)"):
        ik.solve(np.zeros((3, 3)), hand.home)
    with pytest.raises(ValueError, match=r"finite \(4, 3\)"):
        ik.solve(np.full((4, 3), np.nan), hand.home)


def test_a_stalled_solve_stops_early_and_about_where_the_full_one_ends(ik: FingertipIK, hand) -> None:
    plain = FingertipIK(hand, replace(ik.config, stall=0.0))  # the stall rule off: up to 20 iterations
    rng = np.random.default_rng(5)
    saved, seed = 0, hand.home.copy()
    for _ in range(12):
        q = rng.uniform(ik.lower, ik.upper)
        push = rng.normal(size=(4, 3))
        target = ik.fingertips(q) + 0.05 * push / np.linalg.norm(push, axis=1, keepdims=True)  # 5 cm out
        fast, slow = ik.solve(target, seed), plain.solve(target, seed)
        assert fast.iterations <= slow.iterations
        # a stalled finger is left within a millimetre of where all the iterations leave it, reachable ones reached
        assert np.all(fast.errors <= slow.errors + 1e-3)
        assert np.all(fast.q >= ik.lower - 1e-12) and np.all(fast.q <= ik.upper + 1e-12)
        saved += slow.iterations - fast.iterations
        seed = slow.q
    assert saved > 12 * 5  # it does stop early: on average by more than 5 iterations a solve
    # Reachable targets are reached as before.
    target = ik.fingertips(rng.uniform(ik.lower, ik.upper))
    assert ik.solve(target, hand.home).error < 1e-3
