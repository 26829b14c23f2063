"""Building the JSON messages."""

from __future__ import annotations

import json

import numpy as np

from dime_cli.episodes import messages as M
from dime_cli.episodes.recorder import encode_jpeg
from dime_cli.perception.types import HandLandmarks


def test_dumps_turns_numpy_into_json_and_nan_into_null():
    out = json.loads(M.dumps({"a": np.array([1.5, np.nan]), "b": np.float32(2.5), "c": [float("inf")], "d": True}))
    assert out == {"a": [1.5, None], "b": 2.5, "c": [None], "d": True}


def test_jpeg_size_reads_the_header_only():
    jpg = encode_jpeg(np.zeros((48, 64, 3), np.uint8))
    assert M.jpeg_size(jpg) == (64, 48)
    assert M.jpeg_size(b"not a jpeg") is None


def test_image_round_trip_and_time():
    msg = M.image_msg(3_000_000_123, b"\xff\xd8abc", "cam")
    assert msg["timestamp"] == {"sec": 3, "nsec": 123} and M.image_bytes(msg) == b"\xff\xd8abc"


def test_overlay_is_the_skeleton_in_pixels():
    img = np.zeros((21, 3))
    img[:, 0], img[:, 1] = np.linspace(0, 1, 21), 0.5
    msg = M.overlay_msg(0, HandLandmarks(image=img), (640, 480))
    bones, joints = msg["points"]
    assert bones["type"] == 4 and len(bones["points"]) == 2 * len(M.BONES)
    assert joints["points"][20] == {"x": 640.0, "y": 240.0}
    assert M.overlay_msg(0, None, (640, 480))["points"] == []


def test_fingertips_and_transforms():
    tips = np.arange(12.0).reshape(4, 3)
    msg = M.fingertips_msg(tips)
    np.testing.assert_array_equal(M.tips_array(msg), tips)
    tf = M.tf_msg(5, tips, tips + 1, (np.zeros(3), np.array([0.0, 1.0, 0.0, 0.0])))["transforms"]
    assert [t["child_frame_id"] for t in tf][:5] == ["index_tip", "middle_tip", "ring_tip", "thumb_tip", "index_target"]
    assert tf[-1]["rotation"] == {"x": 1.0, "y": 0.0, "z": 0.0, "w": 0.0}  # w x y z in, x y z w out
