"""``dime record`` on the teleop loop: real MCAP episodes that replay exactly, operator keys, crash leftovers."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
from rich.console import Console

from dime_cli.cli import main
from dime_cli.episodes.reader import open_episode
from dime_cli.loop.replay import ReplayConfig, replay_episode
from dime_cli.teleop.keys import DISCARD, SAVE, START, KeyReader
from dime_cli.teleop.recording import RecordConfig, record_episodes
from dime_cli.teleop.session import TeleopConfig


def _config(**kw) -> TeleopConfig:
    return TeleopConfig(source="demo", task="rotate", headless=True, **kw)


def test_recorded_episode_has_every_stream_and_replays_exactly(tmp_path: Path) -> None:
    summaries = record_episodes(_config(), RecordConfig(out=tmp_path, max_seconds=2.0, robot_image_hz=5.0))
    assert len(summaries) == 1 and summaries[0].status == "max_seconds"
    ep = open_episode(summaries[0].path)
    assert ep.meta["task"] == "rotate" and ep.meta["operator"] == "human" and ep.meta["seed"] == "0"
    assert [a.name for a in ep.attachments()] == ["default.json"]  # the calibration profile travels with it
    t, q, _, _ = ep.joint_states()
    assert q.shape == (len(t), 16)
    assert 590 <= len(t) <= 610  # 300 Hz for 2 s
    assert np.allclose(np.diff(t), 1 / 300, atol=1e-6)
    raw, kept = ep.transitions(raw=True), ep.transitions()
    assert raw.states.shape[1] == 15 and raw.actions.shape[1] == 12
    assert 9 <= len(raw) <= 11 and 0 < len(kept) <= len(raw)  # 5 Hz, then the 2 cm filter
    images = list(ep.messages("/robot/image"))
    assert 9 <= len(images) <= 11  # the robot image at 5 Hz
    assert ep.meta["robot_image_quality"] == "full"  # its render look, for the image policies that learn from it
    result = replay_episode(summaries[0].path, ReplayConfig(speed=0, headless=True))
    assert result.match and result.tip_error_max < 1e-6 and result.object_error_max < 1e-6


def test_real_time_recording_gets_every_control_step_from_the_control_process(tmp_path: Path) -> None:
    summaries = record_episodes(
        _config(realtime=True), RecordConfig(out=tmp_path, count=2, max_seconds=1.0, robot_image_hz=0)
    )
    assert [s.status for s in summaries] == ["max_seconds", "max_seconds"]
    for summary in summaries:  # the second episode starts from a fresh reset of the child's scene
        ep = open_episode(summary.path)
        t, q, _, _ = ep.joint_states()
        assert 290 <= len(t) <= 320 and 0 <= t[0] < 0.05  # 300 Hz for 1 s, from the reset on
        assert np.allclose(np.diff(t), 1 / 300, atol=1e-6)  # not one step lost between the processes
        assert len(list(ep.messages("/object/pose"))) >= 25
        assert ep.meta["robot_image_quality"] == ""  # no robot images, no look


def test_keys_discard_then_save(tmp_path: Path) -> None:
    pressed = iter([START, DISCARD, START, SAVE])
    seen = {"frames": 0}

    class Operator(KeyReader):
        """An operator pressing one key every 10 frames (no terminal involved)."""

        def poll(self):
            seen["frames"] += 1
            return next(pressed, None) if seen["frames"] % 10 == 0 else None

    keys = Operator(enabled=False, interactive=True)
    out = io.StringIO()
    summaries = record_episodes(
        _config(), RecordConfig(out=tmp_path, count=2, robot_image_hz=0), console=Console(file=out), keys=keys
    )
    assert len(summaries) == 1 and summaries[0].status == "operator"
    assert sorted(p.name for p in tmp_path.iterdir()) == [summaries[0].path.name]  # the discarded one is gone
    assert "discarded" in out.getvalue()


def test_interrupted_episode_is_reported_on_the_next_run(tmp_path: Path) -> None:
    part = tmp_path / "rotate-20260101-000000-000.mcap.part"
    part.write_bytes(b"\x89MCAP0\r\n")  # the magic of a file cut right after its header
    out = io.StringIO()
    record_episodes(
        _config(), RecordConfig(out=tmp_path, max_seconds=0.3, robot_image_hz=0), console=Console(file=out, width=200)
    )
    assert "interrupted episode" in out.getvalue() and "dime replay --repair" in out.getvalue()
    assert part.read_bytes() == b"\x89MCAP0\r\n"  # untouched


def test_cli_record_headless(tmp_path: Path) -> None:
    code = main(
        [
            "record",
            "--task",
            "rotate",
            "--source",
            "demo",
            "--headless",
            "--out",
            str(tmp_path),
            "--max-seconds",
            "0.5",
            "--robot-image-hz",
            "0",
            "--option",
            "time_limit=0.3",  # a task option: the episode ends on the task's timeout, before --max-seconds
        ]
    )
    assert code == 0
    (path,) = tmp_path.glob("*.mcap")
    ep = open_episode(path)
    assert json.loads(ep.meta["task_options"])["time_limit"] == 0.3
    assert ep.outcome["status"] == "timeout" and float(ep.outcome["duration_s"]) < 0.45
    assert main(["record", "--task", "none", "--headless", "--out", str(tmp_path)]) == 2


def test_cli_record_films_the_run_side_by_side(tmp_path: Path, capsys) -> None:
    import cv2

    video = tmp_path / "run.mp4"
    args = ["record", "--task", "rotate", "--source", "demo", "--out", str(tmp_path / "eps"), "--count", "2"]
    args += ["--max-seconds", "0.5", "--robot-image-hz", "0", "--side-by-side", str(video), "--view-size", "160x120"]
    assert main(args) == 0
    assert len(list((tmp_path / "eps").glob("*.mcap"))) == 2  # --side-by-side implies --headless: no key waits
    cap = cv2.VideoCapture(str(video))
    frames = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    size = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
    cap.release()
    assert size == (320, 120)  # camera | rendered hand, each half --view-size
    assert frames >= 2 * 15  # both episodes' 0.5 s at the demo's 30 fps
    capsys.readouterr()
    code = main(["record", "--operator", "scripted", "--task", "flip", "--side-by-side", str(video), "--out", "x"])
    assert code == 2 and "--side-by-side applies to --operator human only" in capsys.readouterr().err
