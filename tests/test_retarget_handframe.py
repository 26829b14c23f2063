"""Hand-relative frames: invariance to whole-hand motion, rejection of unusable landmarks, chirality."""

from __future__ import annotations

import numpy as np
import pytest

from dime_cli.retarget import synthetic as S
from dime_cli.retarget.compare import load_clips, perturb
from dime_cli.retarget.handframe import (
    HandFrameConfig,
    RejectedLandmarks,
    check_landmarks,
    estimate_chirality,
    isotropic,
    planar_coords,
    spatial_coords,
)

CFG = HandFrameConfig()


def _hand(pose: S.HandPose = S.CURLED, **placement) -> np.ndarray:
    return S.project(S.hand_points(pose), S.Placement(**placement))


@pytest.mark.parametrize("motion", ["shift", "roll", "scale"])
def test_planar_coords_ignore_in_image_motion(motion):
    img = _hand(S.thumb_corner_poses()["across"])
    assert np.allclose(planar_coords(perturb(img, motion), CFG), planar_coords(img, CFG), atol=1e-12)


def test_spatial_coords_ignore_rotation_out_of_the_image():
    img = _hand()
    base = spatial_coords(isotropic(img, CFG.aspect), right=True)
    tilted = spatial_coords(isotropic(perturb(img, "tilt"), CFG.aspect), right=True)
    assert np.allclose(tilted, base, atol=1e-12)
    # ...whereas the planar frame sees a tilted hand differently (the paper's 2D limitation).
    assert np.abs(planar_coords(perturb(img, "tilt"), CFG) - planar_coords(img, CFG)).max() > 0.05


def test_aspect_ratio_matters():
    # A hand turned in a 4:3 image keeps its shape only when x is scaled by the aspect ratio.
    img = _hand()
    square = HandFrameConfig(aspect=1.0)
    assert np.abs(planar_coords(perturb(img, "roll"), square) - planar_coords(img, square)).max() > 0.1


def test_lateral_axis_points_to_the_pinky_for_either_hand():
    for mirror in (False, True):
        c = planar_coords(_hand(S.OPEN, mirror=mirror), CFG)
        assert c[17, 1] > 0 > c[5, 1]  # pinky knuckle on +lateral, index knuckle on -lateral


def test_curled_fingers_bend_towards_the_palm_normal():
    right = spatial_coords(isotropic(_hand(), CFG.aspect), right=True)
    left = spatial_coords(isotropic(_hand(mirror=True), CFG.aspect), right=False)
    for c in (right, left):
        assert np.all(c[[8, 12, 16, 20], 2] > 0.2)  # curled tips are palm-wards
    assert np.allclose(right, left, atol=1e-9)  # a mirrored hand gives the same coordinates


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda a: a.__setitem__((3, 0), np.nan), "landmarks contain NaN or infinity"),
        (lambda a: a.__setitem__((3, 1), 2.0), "landmarks lie outside the image range"),
        (lambda a: a.__setitem__(slice(None), a[0]), "the palm is 0.000 image heights long, below 0.02"),
    ],
)
def test_unusable_landmarks_are_rejected(edit, message):
    img = _hand()
    edit(img)
    with pytest.raises(RejectedLandmarks, match="^" + message.replace("(", r"\(").replace(")", r"\)") + "$"):
        planar_coords(img, CFG)


def test_wrong_shape_is_rejected():
    with pytest.raises(RejectedLandmarks, match=r"landmarks must be \(21, 3\), got \(20, 3\)"):
        check_landmarks(np.zeros((20, 3)), CFG)


def test_hand_pointing_at_the_camera_is_rejected():
    with pytest.raises(RejectedLandmarks, match="points at the camera"):
        planar_coords(_hand(S.OPEN, pitch=1.2), CFG)
    planar_coords(_hand(S.OPEN, pitch=0.6), CFG)  # a moderate tilt is fine


def test_config_is_validated():
    from dime_cli.errors import ConfigError

    with pytest.raises(ConfigError, match="chirality must be right, left or auto, got 'up'"):
        HandFrameConfig(chirality="up")
    with pytest.raises(ConfigError, match=r"aspect \(image width / height\) must be > 0, got 0"):
        HandFrameConfig(aspect=0)


def test_chirality_of_synthetic_hands():
    assert estimate_chirality(_hand()[None], CFG.aspect) == "right"
    assert estimate_chirality(_hand(mirror=True)[None], CFG.aspect) == "left"


def test_chirality_of_real_fists(shared_dir):
    clips = dict(load_clips(shared_dir / "data" / "hands" / "sequences"))
    # Clips where the fingers clearly bend (fists and waving) agree with their hand labels.
    for name in ("right_5/right", "right_6/right", "left_2/right", "wave_4/right", "wave_4/left", "back_0/left"):
        assert estimate_chirality(clips[name], 4 / 3) == name.split("/")[1], name
