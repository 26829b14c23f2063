"""The negative table: every command crossed with the usual mistakes gives one line, its exit code, no traceback,
and leaves the files that existed before unchanged (docs/commands.md, "Errors" and "Vocabulary").

In-process through ``dime_cli.cli.main`` (fast); Ctrl-C and kill -9 in subprocesses.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dime_cli.cli import main
from dime_cli.retarget.demo import calibration_sequence

DEMOS = Path(__file__).resolve().parents[1] / "dime_cli" / "learn" / "data"
EPISODE = sorted((DEMOS / "flip").glob("*.mcap"))[0]


@pytest.fixture(scope="module")
def bad(tmp_path_factory) -> Path:
    """A folder of broken inputs (and good ones to break): what a user might pass by mistake."""
    d = tmp_path_factory.mktemp("bad")
    good = calibration_sequence(frames_per_pose=6, transition=0)
    np.save(d / "poses.npy", good)
    (d / "corrupt.npy").write_bytes(b"\x93NUMPY garbage " * 10)
    (d / "truncated.npy").write_bytes((d / "poses.npy").read_bytes()[:200])
    np.save(d / "shape.npy", np.zeros((10, 20, 3), np.float32))
    np.save(d / "nan.npy", np.full((30, 21, 3), np.nan, np.float32))
    (d / "corrupt.json").write_text("{ not json")
    (d / "wrong.json").write_text(json.dumps({"version": 1, "hand": "allegro_right"}))
    (d / "nan.json").write_text(
        (Path(__file__).resolve().parents[1] / "calibration" / "default.json").read_text().replace("0.", "NaN", 1)
    )
    (d / "corrupt.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 100)
    raw = EPISODE.read_bytes()
    (d / "truncated.mcap").write_bytes(raw[: len(raw) // 2])
    shutil.copy(EPISODE, d / "good.mcap")
    (d / "corrupt.npz").write_bytes(b"PK\x03\x04 not a zip")
    np.savez(d / "wrongkeys.npz", states=np.zeros((3, 4)))
    (d / "policy.npz").write_bytes(b"not a policy")
    (d / "afile").write_text("a file where a folder must be")
    (d / "empty").mkdir()
    return d


def _cases(d: Path) -> list[tuple[str, list[str], int, str]]:
    """(id, argv, exit code, start of the one line on stderr)."""
    E = "error: "
    ep, none = str(d / "good.mcap"), str(d / "missing.npy")
    src = ["--headless", "--duration", "0.2", "--source"]
    scripted_rotate, GAIT = ["eval", "--policy", "scripted", "--task", "rotate"], "the rotate gait"
    return [
        # missing, corrupt, truncated, wrong-shape and NaN inputs
        ("teleop-missing", ["teleop", *src, none], 2, E + f"{none}: no such file"),
        ("teleop-corrupt", ["teleop", *src, str(d / "corrupt.npy")], 2, E + f"{d / 'corrupt.npy'}"),
        ("teleop-truncated", ["teleop", *src, str(d / "truncated.npy")], 2, E + f"{d / 'truncated.npy'}"),
        ("teleop-shape", ["teleop", *src, str(d / "shape.npy")], 2, E + f"{d / 'shape.npy'}"),
        ("record-missing", ["record", "--headless", "-o", str(d / "eps"), "--source", none], 2, E + none),
        ("calibrate-missing", ["calibrate", "--yes", "--source", none], 2, E + f"{none}: no such file"),
        ("calibrate-corrupt", ["calibrate", "--yes", "--source", str(d / "corrupt.npy")], 2, E + str(d)),
        ("calibrate-truncated", ["calibrate", "--yes", "--source", str(d / "truncated.npy")], 2, E + str(d)),
        ("calibrate-shape", ["calibrate", "--yes", "--source", str(d / "shape.npy")], 2, E + str(d)),
        (
            "calibrate-nan",
            ["calibrate", "--yes", "--source", str(d / "nan.npy"), "-o", str(d / "x.json")],
            2,
            E + "could not capture the 'Fingers open' pose in 3 tries: hand not usable (no hand in view)",
        ),
        ("replay-missing", ["replay", str(d / "none.mcap")], 2, E + str(d / "none.mcap")),
        ("replay-corrupt", ["replay", str(d / "corrupt.mcap"), "--headless"], 2, E + str(d / "corrupt.mcap")),
        ("replay-truncated", ["replay", str(d / "truncated.mcap"), "--headless"], 2, E + str(d / "truncated.mcap")),
        ("info-corrupt", ["replay", "--info", str(d / "corrupt.mcap")], 2, E + str(d / "corrupt.mcap")),
        ("info-empty", ["replay", "--info", str(d / "empty")], 2, E + str(d / "empty")),
        (
            "export-corrupt",
            ["replay", "--export", "npz", str(d / "corrupt.mcap"), "-o", str(d / "x.npz")],
            2,
            E + str(d / "corrupt.mcap"),
        ),
        ("repair-complete", ["replay", "--repair", ep], 2, E + f"{ep}: is a complete episode"),
        ("train-missing", ["train", "inn", "--data", str(d / "none"), "-o", str(d / "p.npz")], 2, E + str(d)),
        (
            "train-corrupt",
            ["train", "inn", "--data", str(d / "corrupt.npz"), "-o", str(d / "p.npz")],
            2,
            E + f"{d / 'corrupt.npz'}: not a readable .npz archive",
        ),
        (
            "train-wrongkeys",
            ["train", "inn", "--data", str(d / "wrongkeys.npz"), "-o", str(d / "p.npz")],
            2,
            E + f"{d / 'wrongkeys.npz'}: not a demonstrations archive",
        ),
        (
            "train-mcap-corrupt",
            ["train", "inn", "--data", str(d / "corrupt.mcap"), "-o", str(d / "p.npz")],
            2,
            E + str(d / "corrupt.mcap"),
        ),
        ("eval-missing", ["eval", "--policy", str(d / "none.npz")], 2, E + str(d / "none.npz")),
        ("eval-corrupt", ["eval", "--policy", str(d / "policy.npz")], 2, E + str(d / "policy.npz")),
        # bad profiles
        ("profile-missing", ["teleop", *src, "demo", "--profile", str(d / "none.json")], 2, E + str(d / "none.json")),
        (
            "profile-corrupt",
            ["teleop", *src, "demo", "--profile", str(d / "corrupt.json")],
            2,
            E + str(d / "corrupt.json"),
        ),
        ("profile-wrong", ["teleop", *src, "demo", "--profile", str(d / "wrong.json")], 2, E + str(d / "wrong.json")),
        ("profile-nan", ["teleop", *src, "demo", "--profile", str(d / "nan.json")], 2, E + str(d / "nan.json")),
        (
            "calibrate-base",
            ["calibrate", "--yes", "--source", "demo", "--base", str(d / "corrupt.json")],
            2,
            E + str(d / "corrupt.json"),
        ),
        # unknown names
        ("teleop-task", ["teleop", "--task", "juggle"], 2, E + "--task: unknown task 'juggle' (tasks: flip,"),
        ("record-task", ["record", "--task", "none"], 2, E + "--task: unknown task 'none'"),
        ("sim-task", ["sim", "--task", "juggle"], 2, E + "--task: unknown task 'juggle'"),
        ("eval-task", ["eval", "--policy", "scripted", "--task", "juggle"], 2, E + "--task: unknown task"),
        ("train-task", ["train", "inn", "--task", "juggle", "-o", str(d / "p.npz")], 2, E + "--task: unknown task"),
        ("train-method", ["train", "juggle", "-o", str(d / "p.npz")], 2, E + "unknown method 'juggle'"),
        ("table-task", ["table", "--tasks", "flip,juggle"], 2, E),
        ("table-method", ["table", "--methods", "juggle"], 2, E),
        ("teleop-backend", ["teleop", "--backend", "robot", *src, "demo"], 2, E),
        ("teleop-retargeter", ["teleop", "--retargeter", "magic", *src, "demo"], 2, E),
        ("teleop-hand", ["teleop", "--hand", "nohand", *src, "demo"], 2, E),
        (
            "sim-camera",
            ["sim", "--out", str(d / "v.mp4"), "--camera", "moon", "--duration", "0.1"],
            2,
            E + "the scene has no camera 'moon'",
        ),
        ("export-kind", ["replay", "--export", "csv", ep, "-o", str(d / "x.csv")], 2, E + "--export must be npz"),
        ("record-operator", ["record", "--operator", "robot"], 2, E + "--operator must be"),
        ("can-interface", ["can", "info", "--interface", "bogus"], 2, E),
        ("can-pose", ["can", "hold", "--interface", "virtual", "--pose", "fist"], 2, E + "--pose: expected"),
        ("can-fault", ["can", "emulate", "--fault", "fire"], 2, E + "--fault: expected one of"),
        ("bench-area", ["bench", "warp"], 2, E),
        ("option", ["teleop", "--bogus"], 2, E + "No such option: --bogus"),
        # zero and negative numbers
        ("teleop-duration-neg", ["teleop", "--duration", "-1"], 2, E + "--duration: must be > 0, got -1"),
        ("teleop-duration-0", ["teleop", "--duration", "0"], 2, E + "--duration: must be > 0, got 0"),
        ("teleop-duration-nan", ["teleop", "--duration", "nan"], 2, E + "--duration: must be a finite number"),
        ("record-max-seconds", ["record", "--max-seconds", "-3"], 2, E + "--max-seconds: must be > 0, got -3"),
        ("record-count", ["record", "--count", "0"], 2, E + "--count: "),
        ("can-hold-seconds", ["can", "hold", "--seconds", "-1"], 2, E + "--duration: must be > 0, got -1"),
        ("can-monitor-seconds", ["can", "monitor", "--seconds", "-1"], 2, E + "--duration: must be >= 0, got -1"),
        ("eval-action-hz", ["eval", "--policy", "scripted", "--action-hz", "0"], 2, E + "--action-hz: must be > 0"),
        ("eval-trials", ["eval", "--policy", "scripted", "--trials", "0"], 2, E + "--trials: "),
        ("eval-stream-hz", ["eval", "--policy", "scripted", "--stream-hz", "-1"], 2, E + "--stream-hz: must be >= 0"),
        # typed config fields: --option (task, learner) and --gait
        (
            "eval-gait-kind",
            [*scripted_rotate, "--gait", "centring=deep"],
            2,
            E + GAIT + ": option 'centring' must be a number",
        ),
        (
            "eval-gait-name",
            [*scripted_rotate, "--gait", "speed=2"],
            2,
            E + GAIT + " has no option 'speed' (options: period,",
        ),
        (
            "eval-gait-pair",
            [*scripted_rotate, "--gait", "centring"],
            2,
            E + "--gait: expected KEY=VALUE (e.g. centring=",
        ),
        (
            "eval-gait-hold",
            ["eval", "--policy", "hold", "--gait", "depth=1"],
            2,
            E + "--gait: only the scripted operator",
        ),
        ("record-gait", ["record", "--operator", "scripted", "--gait", "period=[1]", "-o", str(d / "g")], 2, E + GAIT),
        (
            "record-gait-human",
            ["record", "--source", "demo", "--gait", "period=1"],
            2,
            E + "--gait applies to --operator scripted only",
        ),
        (
            "train-epochs-kind",
            ["train", "bc", "--option", "epochs=abc", "-o", str(d / "p.npz")],
            2,
            E + "bc: option 'epochs' must be a whole number, got 'abc'",
        ),
        (
            "train-inn-weights",
            ["train", "inn", "--option", "weights=3", "-o", str(d / "p.npz")],
            2,
            E + "inn: option 'weights' must be a list of numbers",
        ),
        (
            "train-vinn-byol",
            ["train", "vinn", "--option", "byol_lr=x", "-o", str(d / "p.npz")],
            2,
            E + "vinn: option 'byol_lr' must be a number",
        ),
        ("sim-fps", ["sim", "--fps", "0"], 2, E + "--fps: must be > 0, got 0"),
        ("sim-width", ["sim", "--width", "-5"], 2, E + "--width: must be > 0"),
        ("replay-speed", ["replay", ep, "--speed", "0"], 2, E + "--speed: must be > 0, got 0"),
        (
            "export-threshold",
            ["replay", "--export", "npz", ep, "-o", "x.npz", "--threshold", "-1"],
            2,
            E + "--threshold: must be >= 0",
        ),
        ("calibrate-frames", ["calibrate", "--frames", "1"], 2, E + "--frames: "),
        ("calibrate-spread", ["calibrate", "--max-spread", "0"], 2, E + "--max-spread: must be > 0"),
        ("calibrate-countdown", ["calibrate", "--countdown", "-2"], 2, E + "--countdown: must be >= 0"),
        ("train-demos", ["train", "inn", "--demos", "0", "-o", "p.npz"], 2, E + "--demos: "),
        ("table-trials", ["table", "--trials", "0"], 2, E + "--trials: "),
        ("emulate-fault-after", ["can", "emulate", "--fault-after", "-1"], 2, E + "--fault-after: must be >= 0"),
        # missing folders and files in the way
        (
            "emulate-log-in-a-file",
            ["can", "emulate", "--seconds", "0.1", "--log", str(d / "afile" / "x.json")],
            2,
            E + f"{d / 'afile'}: a file is in the way",
        ),
        (
            "record-out-is-a-file",
            ["record", "--operator", "scripted", "--task", "flip", "-o", str(d / "afile")],
            2,
            E + f"{d / 'afile'}: a file is in the way",
        ),
        (
            "sim-out-in-a-file",
            ["sim", "--out", str(d / "afile" / "v.mp4"), "--duration", "0.1"],
            2,
            E + f"{d / 'afile'}: a file is in the way",
        ),
        ("export-no-out", ["replay", "--export", "npz", ep], 2, E + "--export needs --out"),
        ("landmarks-missing", ["landmarks", str(d / "none.mp4"), "-o", str(d / "l.npy")], 2, E + str(d / "none.mp4")),
        ("landmarks-out", ["landmarks", str(d / "poses.npy"), "-o", str(d / "l.txt")], 2, E),
        ("landmarks-threads", ["landmarks", "x.mp4", "-o", "l.npy", "--threads", "0"], 2, E + "--threads: "),
        (
            "train-out-in-a-file",
            ["train", "inn", "--task", "flip", "--demos", "1", "-o", str(d / "afile" / "p.npz")],
            2,
            E + f"{d / 'afile'}: a file is in the way",
        ),
        (
            "export-out-in-a-file",
            ["replay", "--export", "npz", ep, "-o", str(d / "afile" / "x.npz")],
            2,
            E + f"{d / 'afile'}: a file is in the way",
        ),
        (
            "calibrate-out-in-a-file",
            ["calibrate", "--source", "demo", "--yes", "-o", str(d / "afile" / "me.json")],
            2,
            E + f"{d / 'afile'}: a file is in the way",
        ),
        ("compare-no-sequences", ["calibrate", "--compare"], 2, E + "--compare needs --sequences"),
        (
            "record-unknown-task-option",
            ["record", "--operator", "scripted", "--task", "spin", "--option", "nope=1", "-o", str(d / "new")],
            2,
            E + "task 'spin' has no option 'nope'",
        ),
        (
            "record-bad-task-option",
            ["record", "--task", "spin", "--option", "target_noise_deg=200", "-o", str(d / "new")],
            2,
            E + "task option 'target_noise_deg'",
        ),
        ("teleop-option-without-task", ["teleop", "--task", "none", "--option", "time_limit=3"], 2, E + "--option: "),
    ]


def _fingerprint(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha1(p.read_bytes()).hexdigest() for p in folder.rglob("*") if p.is_file()
    }


CASE_IDS = [c[0] for c in _cases(Path("/x"))]


@pytest.mark.parametrize("case", CASE_IDS)
def test_a_mistake_gives_one_line_and_changes_nothing(case, bad, capfd, monkeypatch):
    monkeypatch.chdir(bad)
    _, argv, code, start = next(c for c in _cases(bad) if c[0] == case)
    before = _fingerprint(bad)
    assert main(argv) == code
    out, err = capfd.readouterr()
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith(start), lines[0]
    assert "Traceback" not in out + err
    after = _fingerprint(bad)
    assert {k: v for k, v in before.items() if after.get(k) != v} == {}  # nothing that existed was changed


def _dime(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "dime_cli", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def _first_line(proc: subprocess.Popen, timeout: float = 60.0) -> str:
    """The first line the command prints (it is running by then)."""
    import select

    ready, _, _ = select.select([proc.stdout], [], [], timeout)
    assert ready, "the command printed nothing"
    assert proc.stdout is not None
    return proc.stdout.readline()


def _wait_for(path: Path, pattern: str, timeout: float = 60.0) -> None:
    end = time.monotonic() + timeout
    while not list(path.glob(pattern)):
        assert time.monotonic() < end, f"no {pattern} under {path}"
        time.sleep(0.1)


def test_ctrl_c_keeps_the_episode_and_exits_130(tmp_path):
    out = tmp_path / "eps"
    proc = _dime("record", "--operator", "scripted", "--task", "rotate", "--count", "3", "-o", str(out))
    _wait_for(out, "*.mcap.part")
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    kept = list(out.glob("*.mcap"))
    assert len(kept) >= 1 and not list(out.glob("*.part"))
    assert stderr.strip().splitlines()[-1] == f"interrupted: kept {kept[-1]} (interrupted)"
    assert main(["replay", "--info", str(kept[-1]), "--json"]) == 0


def test_ctrl_c_in_eval_and_train_exits_130(tmp_path):
    for args in (
        ("eval", "--policy", "scripted", "--task", "rotate", "--trials", "50"),
        # enough epochs that the interrupt lands in training (the default trains flip in about 4 s here)
        ("train", "bc", "--task", "flip", "--epochs", "100000", "-o", str(tmp_path / "bc.npz")),
    ):
        proc = _dime(*args)
        time.sleep(4)
        proc.send_signal(signal.SIGINT)
        try:
            _, stderr = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:  # kill it, or it trains on beside the rest of the suite
            proc.kill()
            pytest.fail(f"dime {args[0]} still ran 60 s after Ctrl-C; its stderr: {proc.communicate()[1]}")
        assert proc.returncode == 130 and "Traceback" not in stderr, stderr
        assert stderr.strip().splitlines()[-1].startswith("interrupted: ")
    assert not (tmp_path / "bc.npz").exists()  # no half-trained policy


@pytest.mark.parametrize("delay", [0.1, 0.3, 0.5, 0.8])
def test_ctrl_c_while_the_command_line_loads_exits_130_without_a_traceback(delay):
    # early enough to land in the interpreter's start, dime's imports or the commands' registration
    proc = _dime("sim", "--task", "flip", "--headless", "--duration", "60")
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "Traceback" not in stderr, stderr
    assert stderr.strip().splitlines()[-1].startswith("interrupted: ")


def test_ctrl_c_stops_the_emulator_and_keeps_its_log(tmp_path):
    log = tmp_path / "logs" / "emu.json"
    proc = _dime("can", "emulate", "--channel", "127.0.0.1:0", "--log", str(log))  # a free port: runs never collide
    _first_line(proc)  # the emulator is up
    time.sleep(1)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130 and stdout.endswith("\n"), stderr
    assert stderr.strip().splitlines()[-1] == f"interrupted: kept {log}"
    assert json.loads(log.read_text())["servo_on"] is False


def test_kill_9_leaves_a_part_file_that_info_reports_and_repair_recovers(tmp_path, capsys):
    out = tmp_path / "eps"
    proc = _dime("record", "--operator", "scripted", "--task", "rotate", "--count", "3", "-o", str(out))
    _wait_for(out, "*.mcap.part")
    end = time.monotonic() + 60
    while next(out.glob("*.mcap.part")).stat().st_size < 20_000:  # some chunks written
        assert time.monotonic() < end
        time.sleep(0.1)
    proc.kill()
    proc.communicate(timeout=30)
    part = next(out.glob("*.mcap.part"))
    before = part.read_bytes()
    code = main(["replay", "--info", str(out), "--json"])
    rows = json.loads(capsys.readouterr().out)
    assert code == 0 and [r["status"] for r in rows if r["file"] == part.name] == ["truncated"]
    assert main(["replay", "--info", str(out)]) == 0
    assert "1 truncated with" in capsys.readouterr().out  # the totals say what the table shows
    assert main(["replay", "--repair", str(part)]) == 0
    assert part.read_bytes() == before  # the original is left as it was


def test_ctrl_c_in_teleop_keeps_the_video(tmp_path):
    video = tmp_path / "clips" / "run.mp4"
    proc = _dime("teleop", "--source", "demo", "--realtime", "--out", str(video))
    end = time.monotonic() + 60
    while not (video.parent.is_dir() and any(video.parent.iterdir())):  # the video writer has started
        assert time.monotonic() < end
        time.sleep(0.1)
    time.sleep(2)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "Traceback" not in stderr, stderr
    assert stderr.strip().splitlines()[-1] == f"interrupted: kept {video}"
    import cv2

    cap = cv2.VideoCapture(str(video))
    assert cap.read()[0]  # a playable video of the run so far
    cap.release()


def test_missing_output_folders_are_created(tmp_path, capsys):
    assert main(["sim", "--task", "flip", "--out", str(tmp_path / "a" / "b" / "v.mp4"), "--duration", "0.1"]) == 0
    assert (tmp_path / "a" / "b" / "v.mp4").stat().st_size > 0
    assert main(["calibrate", "--source", "demo", "--yes", "--out", str(tmp_path / "c" / "d" / "me.json")]) == 0
    assert (tmp_path / "c" / "d" / "me.json").is_file()


def test_ctrl_c_in_a_teleoperated_recording_keeps_the_episode(tmp_path):
    out = tmp_path / "eps"
    proc = _dime("record", "--source", "demo", "--headless", "--realtime", "--robot-image-hz", "0", "-o", str(out))
    _wait_for(out, "*.mcap.part")
    time.sleep(2)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "Traceback" not in stderr, stderr
    (kept,) = out.glob("*.mcap")
    assert stderr.strip().splitlines()[-1] == f"interrupted: kept {kept} (interrupted)"


@pytest.mark.parametrize("command", [["replay", str(EPISODE)], ["sim", "--duration", "0.1"], ["teleop"]])
def test_a_window_without_a_display_is_one_line(command, monkeypatch, capsys):
    """--headless means no windows everywhere: without it and without a display every command says so alike."""
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(command) == 2
    assert capsys.readouterr().err == (
        "error: no display for the viewer: use --headless (with --out clip.mp4 to see the run)\n"
    )
