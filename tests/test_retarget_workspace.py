"""The robot side: every target the planar map can produce is reachable; geometry helpers."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from dime_cli.control.ik import FingertipIK
from dime_cli.hand.description import load_hand
from dime_cli.retarget.calibration import default_profile_path, load_profile
from dime_cli.retarget.workspace import apply_homography, homography, inside_quad, planar_region, reach, workspace_box


@pytest.mark.parametrize("hand_name", ["allegro_right", "allegro_left"])
def test_default_planar_region_is_reachable(hand_name):
    desc = load_hand(hand_name)
    profile = load_profile(default_profile_path(hand_name))
    targets = planar_region(profile.robot, n=7)  # 49 targets spanning every finger's segment/patch and the thumb quad
    report = reach(desc, targets, FingertipIK(desc))
    assert report.max_error < 1.5e-3, report.errors.max(axis=0)
    assert report.limit_margin >= desc.soft_margin - 1e-9  # inside the joint limits, with the soft margin


def test_unreachable_targets_are_reported():
    desc = load_hand("allegro_right")
    profile = load_profile()
    far = planar_region(profile.robot, n=2)[:1].copy()
    far[0, 0, 0] = 0.2  # beyond the index finger's length
    assert reach(desc, far, FingertipIK(desc)).errors[0, 0] > 0.05


def test_workspace_box_contains_home():
    desc = load_hand("allegro_right")
    ik = FingertipIK(desc)
    lower, upper = workspace_box(ik, n=500)
    home = ik.fingertips(desc.home)
    assert np.all(home >= lower - 0.01) and np.all(home <= upper + 0.01)


def test_homography_matches_opencv():
    src = np.array([[0.66, -1.08], [1.1, -0.42], [0.84, 0.24], [0.5, -0.05]])
    dst = np.array([[-0.03, -0.12], [0.008, -0.07], [0.005, 0.02], [-0.03, 0.02]])
    h = homography(src, dst)
    assert np.allclose(h, cv2.getPerspectiveTransform(src.astype(np.float32), dst.astype(np.float32)), atol=1e-5)
    for a, b in zip(src, dst, strict=True):
        assert np.allclose(apply_homography(h, a), b)


def test_inside_quad():
    quad = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    assert inside_quad(quad, [0.5, 0.5]) and inside_quad(quad, [1.0, 1.0])
    assert not inside_quad(quad, [1.01, 0.5]) and not inside_quad(quad, [-0.5, 0.5])
    assert inside_quad(quad[::-1], [0.5, 0.5]) and not inside_quad(quad[::-1], [2, 2])  # either winding
