"""``dime sim``: the scene summary, a headless run to mp4, and one-line errors for bad input."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from dime_cli.cli import main

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("task", ["flip", "spin", "rotate"])
def test_info_describes_the_scene(task: str, capsys) -> None:
    assert main(["sim", "--task", task, "--info"]) == 0
    out = capsys.readouterr().out
    body = {"flip": "block", "spin": "knob", "rotate": "cube"}[task]
    for expected in (
        "success rule",
        f"body '{body}'",
        "palm centre",
        "palm_centre",
        "ffj0 (hinge)",
        "time_limit",
        "object bounds",
    ):
        assert expected in out, expected
    assert ("knob_hinge (hinge)" in out) if task == "spin" else (f"{body}_free (free)" in out)
    # the scripted operator's gait, every field with its default and the docstring under it in the code
    from dime_cli.learn.scripted import gait_fields

    assert "--gait KEY=VALUE" in out
    fields = gait_fields(task)
    assert fields and all(doc for _, doc in fields.values())
    rows = {line.split("\t")[0]: line.split("\t")[1:] for line in out.splitlines() if "\t" in line}
    for name, (default, _) in fields.items():
        assert rows.get(name, [None])[0] == str(default), name


def test_info_shows_options_given_on_the_command_line(capsys) -> None:
    assert (
        main(["sim", "--task", "rotate", "--info", "--option", "target_angle_deg=180", "--option", "cube_size=0.04"])
        == 0
    )
    out = capsys.readouterr().out
    assert "turned 180 degrees" in out and "0.04" in out


def test_headless_run_writes_an_mp4_and_a_summary(tmp_path: Path, capsys) -> None:
    clip = tmp_path / "clip.mp4"
    code = main(
        [
            "sim",
            "--task",
            "rotate",
            "--seed",
            "3",
            "--headless",
            "--out",
            str(clip),
            "--duration",
            "0.2",
            "--width",
            "160",
            "--height",
            "120",
            "--camera",
            "top",
        ]
    )
    assert code == 0
    out = capsys.readouterr().out
    assert "success" in out and "dropped" in out and "rewards" in out and "7 frames" in out
    video = cv2.VideoCapture(str(clip))
    frames = []
    while True:
        ok, frame = video.read()
        if not ok:
            break
        frames.append(frame)
    assert len(frames) == 7  # the reset frame and one every 10 control steps for 0.2 s at 30 fps
    assert frames[0].shape == (120, 160, 3) and frames[0].std() > 5  # a rendered scene, not a blank frame
    assert not list(tmp_path.glob(".*partial*"))


def test_headless_run_without_video(capsys) -> None:
    assert main(["sim", "--task", "spin", "--headless", "--duration", "0.1"]) == 0
    out = capsys.readouterr().out
    assert "0.10 s simulated" in out and "30 control steps" in out


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--task", "juggle", "--info"], "error: --task: unknown task 'juggle' (tasks: flip, spin, rotate, rotate90,"),
        (["--task", "rotate", "--info", "--option", "angle=3"], "error: task 'rotate' has no option 'angle'"),
        (
            ["--task", "rotate", "--info", "--option", "target_angle_deg"],
            "error: --option: expected KEY=VALUE (e.g. target_angle_deg=180), got 'target_angle_deg'",
        ),
        (["--task", "rotate", "--headless", "--duration", "-1"], "error: --duration: must be > 0, got -1"),
        (
            ["--task", "rotate", "--headless", "--out", "clip.avi", "--duration", "0.1"],
            "error: clip.avi: the video file must end in .mp4",
        ),
        (
            ["--task", "rotate", "--headless", "--out", "x.mp4", "--camera", "moon", "--duration", "0.1"],
            "error: the scene has no camera 'moon' (cameras: top, side, closeup)",
        ),
        (["--task", "rotate", "--hand", "nohand.toml", "--info"], "error: nohand.toml: no such hand file"),
    ],
)
def test_bad_input_is_one_line_without_traceback(args: list[str], message: str, capsys) -> None:
    assert main(["sim", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith(message), err
    assert "Traceback" not in err and len(err.strip().splitlines()) <= 2


def test_no_display_asks_for_headless(monkeypatch, capsys) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["sim", "--task", "rotate"]) == 2
    assert "no display for the viewer: use --headless" in capsys.readouterr().err


def test_module_entry_point_runs_without_mujoco_gl(tmp_path: Path) -> None:
    """`python -m dime_cli` with MUJOCO_GL unset and no display picks EGL itself and renders."""
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY")}
    clip = tmp_path / "c.mp4"
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "dime_cli",
            "sim",
            "--task",
            "flip",
            "--headless",
            "--out",
            str(clip),
            "--duration",
            "0.05",
            "--width",
            "64",
            "--height",
            "48",
        ],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr
    assert clip.stat().st_size > 0 and np.isfinite(clip.stat().st_size)
