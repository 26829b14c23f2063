"""Offscreen rendering and mp4 writing: frames of the scene, round trips through OpenCV, safe replacement."""

from __future__ import annotations

from pathlib import Path

import cv2
import mujoco
import numpy as np
import pytest

from dime_cli.errors import ConfigError, DimeError
from dime_cli.render import RENDER_QUALITIES, Renderer, VideoWriter, camera_names
from dime_cli.tasks import make_task
from dime_cli.tasks.base import free_joint_qpos


def _read(path: Path) -> list[np.ndarray]:
    video, frames = cv2.VideoCapture(str(path)), []
    while True:
        ok, frame = video.read()
        if not ok:
            return frames
        frames.append(cv2.cvtColor(frame, cv2.COLOR_BGR2RGB))


def test_renderer_draws_the_scene_from_a_named_camera(hand) -> None:
    task = make_task("rotate")
    model = task.build(hand)
    data = mujoco.MjData(model)
    task.reset(data, seed=0)
    assert camera_names(model) == ["top", "side", "closeup"]
    with Renderer(model, width=96, height=64, camera="top") as renderer:
        frame = renderer.render(data)
        assert frame.shape == (64, 96, 3) and frame.dtype == np.uint8
        data.qpos[free_joint_qpos(model, "cube_free").start + 1] = 5.0  # take the cube out of view
        mujoco.mj_forward(model, data)
        empty = renderer.render(data)
    # Where the two frames differ is the cube: a patch of the size it should be, and orange.
    changed = np.abs(frame.astype(int) - empty.astype(int)).sum(axis=2) > 40
    assert 20 < changed.sum() < 400, changed.sum()
    cube = frame[changed].mean(axis=0)
    assert cube[0] > cube[2] + 60, cube
    with pytest.raises(DimeError, match=r"^the scene has no camera 'front' \(cameras: top, side, closeup\)$"):
        Renderer(model, camera="front")


def test_video_round_trip_keeps_count_size_and_colour(tmp_path: Path) -> None:
    path = tmp_path / "clip.mp4"
    colours = [(200, 30, 30), (30, 200, 30), (30, 30, 200)]
    with VideoWriter(path, fps=10, size=(64, 48)) as writer:
        for colour in colours:
            writer.write(np.full((48, 64, 3), colour, dtype=np.uint8))
        with pytest.raises(ValueError, match=r"frame must be 48x64x3 RGB, got shape \(48, 63, 3\)"):
            writer.write(np.zeros((48, 63, 3), dtype=np.uint8))
    frames = _read(path)
    assert len(frames) == 3 and writer.frames == 3
    for frame, colour in zip(frames, colours, strict=True):
        assert np.abs(frame.reshape(-1, 3).mean(axis=0) - colour).max() < 12
    assert cv2.VideoCapture(str(path)).get(cv2.CAP_PROP_FPS) == pytest.approx(10)


def test_an_interrupted_video_leaves_the_earlier_file_untouched(tmp_path: Path) -> None:
    path = tmp_path / "clip.mp4"
    path.write_bytes(b"an earlier clip")
    with pytest.raises(RuntimeError), VideoWriter(path, fps=30, size=(32, 32)) as writer:
        writer.write(np.zeros((32, 32, 3), dtype=np.uint8))
        raise RuntimeError("interrupted")
    assert path.read_bytes() == b"an earlier clip"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.mp4"]


def test_video_writer_rejects_bad_paths(tmp_path: Path) -> None:
    with pytest.raises(DimeError, match=r"clip\.avi: the video file must end in \.mp4$"):
        VideoWriter(tmp_path / "clip.avi", 30, (32, 32))
    (tmp_path / "afile").write_text("")
    with pytest.raises(DimeError, match=r"afile: a file is in the way of the output folder$"):
        VideoWriter(tmp_path / "afile" / "x.mp4", 30, (32, 32))
    with pytest.raises(DimeError, match=r"^video frame rate must be > 0, got 0$"):
        VideoWriter(tmp_path / "x.mp4", 0, (32, 32))


def test_the_flat_look_keeps_the_scene_and_drops_its_shadows(hand) -> None:
    task = make_task("flip")
    model = task.build(hand)
    data = mujoco.MjData(model)
    task.reset(data, seed=0)
    frames = {}
    for quality in RENDER_QUALITIES:
        with Renderer(model, width=64, height=64, camera="side", quality=quality) as renderer:
            frames[quality] = renderer.render(data).astype(int)
            data.qpos[free_joint_qpos(model, "block_free").start + 1] = 5.0  # the block out of view
            mujoco.mj_forward(model, data)
            empty = renderer.render(data).astype(int)
            task.reset(data, seed=0)
        frames[quality + "-object"] = np.abs(frames[quality] - empty).sum(axis=2) > 40
    # The looks differ (shadows, reflection, multisampling) ...
    assert np.abs(frames["full"] - frames["flat"]).max() > 40
    # ... but show the same object in the same place.
    full, flat = frames["full-object"], frames["flat-object"]
    assert full.sum() > 20 and (full & flat).sum() / (full | flat).sum() > 0.7
    with pytest.raises(ConfigError, match=r"^quality: expected one of full, smooth, flat, got 'video'$"):
        Renderer(model, camera="side", quality="video")
