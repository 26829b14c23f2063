"""Palm detector post-processing: anchors, decoding, weighted NMS, the hand rect (MediaPipe's constants)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dime_cli.perception.palm import (
    TASKS_TARGET_ANGLE,
    AnchorOptions,
    PalmDetection,
    decode_boxes,
    letterbox_rect,
    palm_to_hand_rect,
    sigmoid_scores,
    ssd_anchors,
    weighted_nms,
)
from dime_cli.perception.roi import ROTATION_TARGET


def test_palm_anchors_layout() -> None:
    anchors = ssd_anchors()
    assert anchors.shape == (2016, 4)
    assert np.all(anchors[:, 2:] == 1.0)  # fixed anchor size
    first = anchors[: 24 * 24 * 2].reshape(24, 24, 2, 4)
    assert np.allclose(first[3, 5, 1, :2], [(5 + 0.5) / 24, (3 + 0.5) / 24])
    second = anchors[24 * 24 * 2 :].reshape(12, 12, 6, 4)
    assert np.allclose(second[11, 0, 5, :2], [0.5 / 12, 11.5 / 12])
    sized = ssd_anchors(AnchorOptions(fixed_anchor_size=False))
    # Layer 0 scale 0.1484375 and its interpolated partner sqrt(0.1484375 * next scale).
    next_scale = 0.1484375 + (0.75 - 0.1484375) / 3
    assert np.allclose(sized[:2, 2], [0.1484375, math.sqrt(0.1484375 * next_scale)])


def test_decode_is_relative_to_the_anchor() -> None:
    anchors = np.array([[0.25, 0.75, 1.0, 1.0]])
    raw = np.zeros((1, 18))
    raw[0, :4] = [19.2, -9.6, 38.4, 19.2]  # x, y, w, h in input pixels
    raw[0, 4:6] = [0.0, 96.0]  # first keypoint
    boxes, kps = decode_boxes(raw, anchors)
    assert np.allclose(boxes[0], [0.35 - 0.1, 0.7 - 0.05, 0.35 + 0.1, 0.7 + 0.05])
    assert np.allclose(kps[0, 0], [0.25, 1.25]) and np.allclose(kps[0, 1], [0.25, 0.75])


def test_sigmoid_is_clipped() -> None:
    assert np.allclose(sigmoid_scores([0.0, 1e6, -1e6]), [0.5, 1 / (1 + math.exp(-100)), 1 / (1 + math.exp(100))])


def test_weighted_nms_merges_overlaps() -> None:
    boxes = np.array([[0.0, 0.0, 1.0, 1.0], [0.1, 0.0, 1.1, 1.0], [5.0, 5.0, 6.0, 6.0]])
    kps = np.zeros((3, 7, 2))
    kps[:, 0, 0] = [0.0, 1.0, 9.0]
    scores = np.array([0.6, 0.9, 0.7])
    merged = weighted_nms(boxes, kps, scores)
    assert [round(s, 3) for _, _, s in merged] == [0.9, 0.7]  # the best score of each cluster
    box, kp, _ = merged[0]
    assert np.allclose(box, (boxes[0] * 0.6 + boxes[1] * 0.9) / 1.5)
    assert kp[0, 0] == pytest.approx(0.9 / 1.5)
    assert np.allclose(merged[1][0], boxes[2])


def test_letterbox_of_a_landscape_image() -> None:
    rect, (pad_x, pad_y) = letterbox_rect((640, 480))
    assert (pad_x, pad_y) == (0.0, pytest.approx(0.125))
    assert rect.width == 1.0 and rect.height == pytest.approx(640 / 480)


def _upright_palm() -> PalmDetection:
    kps = np.zeros((7, 2))
    kps[0] = [0.5, 0.6]  # wrist centre
    kps[2] = [0.5, 0.4]  # middle MCP straight above it
    return PalmDetection(box=np.array([0.4, 0.4, 0.2, 0.2]), keypoints=kps, score=0.9)


def test_hand_rect_upright_palm() -> None:
    rect = palm_to_hand_rect(_upright_palm(), (640, 480), ROTATION_TARGET)
    assert rect.rotation == pytest.approx(0.0)
    side = 0.2 * 640  # square_long in pixels, then 2.6x
    assert rect.width * 640 == pytest.approx(2.6 * side) and rect.height * 480 == pytest.approx(2.6 * side)
    # Shifted half the palm box height (before squaring) towards the fingers (up).
    assert rect.y_center == pytest.approx(0.5 - 0.5 * 0.2)
    assert rect.x_center == pytest.approx(0.5)


def test_hand_rect_with_the_tasks_target_angle() -> None:
    """MediaPipe Tasks' 90 *radian* target angle tilts the first crop by 90 - 14 * 2 pi - pi / 2 radians."""
    rect = palm_to_hand_rect(_upright_palm(), (640, 480), TASKS_TARGET_ANGLE)
    tilt = 90.0 - 28 * math.pi - math.pi / 2
    assert rect.rotation == pytest.approx(tilt)
    assert math.degrees(tilt) == pytest.approx(26.62, abs=0.01)
    # The shift follows the tilted axis: up and to the right in pixels.
    dx, dy = (rect.x_center - 0.5) * 640, (rect.y_center - 0.5) * 480
    assert math.hypot(dx, dy) == pytest.approx(0.5 * 0.2 * 480)  # half the palm box height, before squaring
    assert math.atan2(dx, -dy) == pytest.approx(tilt)
