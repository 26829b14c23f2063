"""Frame sources: real files on disk, one-line errors naming the file."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from dime_cli.errors import DimeError
from dime_cli.perception.landmark_files import save_landmarks
from dime_cli.perception.sources import (
    ImageFolderSource,
    LandmarkFileSource,
    VideoFileSource,
    WebcamSource,
    open_source,
)
from dime_cli.perception.synthetic import write_video


def _frames(n: int) -> list[np.ndarray]:
    """Frames whose first pixel encodes their number."""
    frames = []
    for i in range(n):
        image = np.zeros((48, 64, 3), np.uint8)
        image[:, :, 1] = 20 * i
        frames.append(image)
    return frames


def _landmarks(n: int, missing: tuple[int, ...] = ()) -> np.ndarray:
    rng = np.random.default_rng(0)
    lm = rng.uniform(0.1, 0.9, (n, 21, 3))
    lm[list(missing)] = np.nan
    return lm


def test_video_file_yields_every_frame_in_order(tmp_path: Path) -> None:
    video = write_video(_frames(6), tmp_path / "clip.mp4", fps=25)
    with open_source(str(video)) as source:
        assert isinstance(source, VideoFileSource) and source.fps == pytest.approx(25)
        frames = list(source)
    assert [f.index for f in frames] == list(range(6))
    assert [f.stamp for f in frames] == pytest.approx([i / 25 for i in range(6)])
    assert all(f.image.shape == (48, 64, 3) and f.landmarks is None for f in frames)
    greens = [int(f.image[:, :, 1].mean()) for f in frames]
    assert greens == sorted(greens) and greens[-1] > greens[0] + 60  # decoded in order (lossy codec)


def test_unreadable_video_is_a_one_line_error(tmp_path: Path) -> None:
    fake = tmp_path / "broken.mp4"
    fake.write_bytes(b"this is not a video\n" * 10)
    with pytest.raises(DimeError, match=r"broken\.mp4: OpenCV cannot open it as a video"):
        open_source(str(fake))
    with pytest.raises(DimeError, match=r"missing\.mp4: no such video file"):
        VideoFileSource(tmp_path / "missing.mp4")


def test_no_camera_is_a_one_line_error() -> None:
    with pytest.raises(DimeError) as err:
        open_source("57")
    assert str(err.value) == "camera 57: cannot open it (no camera at that index, or it is busy)"
    with pytest.raises(DimeError, match="camera 58"):
        WebcamSource(58)


def test_image_folder_in_natural_order(tmp_path: Path) -> None:
    for i, name in [(0, "frame2.png"), (1, "frame10.png"), (2, "frame1.jpg")]:
        cv2.imwrite(str(tmp_path / name), _frames(3)[i])
    (tmp_path / "notes.txt").write_text("not an image")
    source = open_source(tmp_path, fps=10)
    assert isinstance(source, ImageFolderSource)
    assert [p.name for p in source.files] == ["frame1.jpg", "frame2.png", "frame10.png"]
    frames = list(source)
    assert [f.stamp for f in frames] == pytest.approx([0.0, 0.1, 0.2])
    assert [int(f.image[0, 0, 1]) for f in frames] == [40, 0, 20]
    single = open_source(tmp_path / "frame10.png")
    assert len(single) == 1


def test_image_folder_errors(tmp_path: Path) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(DimeError, match=r"empty: no images in this folder \(expected files ending in .bmp"):
        open_source(empty)
    (empty / "bad.png").write_bytes(b"not a png")
    with pytest.raises(DimeError, match=r"bad\.png: OpenCV cannot read this image"):
        list(ImageFolderSource(empty))


def test_landmark_npy_source(tmp_path: Path) -> None:
    lm = _landmarks(5, missing=(2,))
    path = save_landmarks(tmp_path / "hand.npy", lm)
    with open_source(path, fps=15) as source:
        assert isinstance(source, LandmarkFileSource) and len(source) == 5
        frames = list(source)
    assert frames[2].landmarks is None and frames[2].image is None
    assert np.allclose(frames[4].landmarks.image, lm[4], atol=1e-6)  # stored as float32
    assert frames[4].stamp == pytest.approx(4 / 15)


def test_landmark_jsonl_source_keeps_times(tmp_path: Path) -> None:
    lm = _landmarks(3, missing=(0,))
    path = save_landmarks(tmp_path / "hand.jsonl", lm, stamps=np.array([0.0, 0.05, 0.2]))
    frames = list(open_source(path))
    assert frames[0].landmarks is None
    assert [f.stamp for f in frames] == pytest.approx([0.0, 0.05, 0.2])
    assert np.allclose(frames[2].landmarks.image, lm[2], atol=1e-6)


def test_holistic_sequence_through_open_source(shared_dir: Path) -> None:
    seq = shared_dir / "data" / "hands" / "sequences" / "right_5.npy"
    frames = list(open_source(seq))  # auto: the right hand, seen in 28 of 30 frames
    assert len(frames) == 30 and sum(f.landmarks is None for f in frames) == 2
    assert list(open_source(seq, hand="left"))[0].landmarks is None


def test_demo_source(tmp_path: Path) -> None:
    with pytest.raises(DimeError, match=r"demo landmarks .*nothing\.npy are missing"):
        open_source("demo", demo_path=tmp_path / "nothing.npy")
    demo = save_landmarks(tmp_path / "demo.npy", _landmarks(4))
    assert len(list(open_source("demo", demo_path=demo))) == 4


def test_unknown_and_missing_specs(tmp_path: Path) -> None:
    with pytest.raises(DimeError, match=r"nowhere\.mp4: no such file or folder \(expected a camera index"):
        open_source(tmp_path / "nowhere.mp4")
    odd = tmp_path / "clip.xyz"
    odd.write_text("?")
    with pytest.raises(DimeError, match=r"clip\.xyz: unknown source type \.xyz"):
        open_source(odd)
