"""Every command's output in a pipe (stdout not a terminal): plain lines, final newlines, no foreign warnings, right
plurals (docs/commands.md, "Vocabulary")."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from dime_cli.cli import main
from dime_cli.console import plain_lines, plural

DEMOS = Path(__file__).resolve().parents[1] / "dime_cli" / "learn" / "data"
BOXES = re.compile("[─━│┃╭╮╰╯┏┓┗┛┡┩┳┻╇╈]")
BAD_PLURAL = re.compile(r"(?<![\d.])1 (files|demos|episodes|transitions|frames|trials|tries|identifiers|poses)\b")
FOREIGN = ("[ WARN", "uptime library", "Traceback", "UserWarning", "DeprecationWarning", " object at 0x")


def commands(tmp: Path) -> dict[str, list[str]]:
    return {
        "teleop": ["teleop", "--source", "demo", "--task", "none", "--headless", "--duration", "0.3"],
        "sim": ["sim", "--task", "spin", "--headless", "--duration", "0.1"],
        "replay-info": ["replay", "--info", str(DEMOS / "flip")],
        "replay-export": [
            "replay",
            "--export",
            "npz",
            str(sorted((DEMOS / "flip").glob("*.mcap"))[0]),
            "-o",
            str(tmp / "one.npz"),
        ],
        "calibrate": ["calibrate", "--source", "demo", "--yes", "--out", str(tmp / "me.json")],
        "can-info": ["can", "info", "--interface", "virtual"],
        "can-monitor": ["can", "monitor", "--interface", "virtual", "--demo", "--seconds", "0.3"],
        "can-emulate": ["can", "emulate", "--channel", "127.0.0.1:0", "--seconds", "0.3"],
        "can-hold": ["can", "hold", "--interface", "virtual", "--seconds", "0.3"],
        "eval": ["eval", "--policy", "scripted", "--task", "flip", "--trials", "1"],
        "train": ["train", "inn", "--task", "flip", "--demos", "1", "--out", str(tmp / "inn.npz")],
        "record-scripted": [
            "record",
            "--operator",
            "scripted",
            "--task",
            "flip",
            "--count",
            "1",
            "-o",
            str(tmp / "eps"),
        ],
        "record": ["record", "--source", "demo", "--headless", "--max-seconds", "0.3", "-o", str(tmp / "human")],
        "landmarks": ["landmarks", str(tmp / "hand.mp4"), "-o", str(tmp / "hand.npy")],
    }


NAMES = sorted(commands(Path("/tmp")))


@pytest.mark.parametrize("name", NAMES)
def test_output_in_a_pipe_reads_line_by_line(name, tmp_path, capfd):
    args = commands(tmp_path)[name]
    if name == "landmarks":
        from dime_cli.perception.synthetic import demo_hand_video

        demo_hand_video(tmp_path / "hand.mp4", 4)
    assert main(args) == 0, capfd.readouterr().err
    out, err = capfd.readouterr()
    assert out.strip(), "nothing printed"
    for stream in (out, err):
        if stream:
            assert stream.endswith("\n"), stream[-80:]
        assert "\x1b[" not in stream and not BOXES.search(stream), stream[:400]
        assert not any(word in stream for word in FOREIGN), stream[:400]
        assert not BAD_PLURAL.search(stream), BAD_PLURAL.search(stream).group(0)


def test_a_pipe_through_cat_ends_every_line():
    """A real pipe: `dime can emulate | cat` used to end without a newline, and pcan's import warned."""
    run = subprocess.run(
        f"{sys.executable} -m dime_cli can emulate --seconds 0.2 | cat; "
        f"{sys.executable} -m dime_cli can info 2>&1 | cat; "
        f"{sys.executable} -m dime_cli teleop --source 7 --headless 2>&1 | cat",
        shell=True,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.stdout.endswith("\n") and "dropped\t0\n" in run.stdout
    assert "uptime" not in run.stdout + run.stderr and not BOXES.search(run.stdout)
    assert run.stdout.count("error: cannot open CAN pcan channel") == 1
    assert "error: camera 7: cannot open it" in run.stdout and "[ WARN" not in run.stdout  # OpenCV's own lines


def test_plain_tables_are_tab_separated_lines():
    from rich.table import Table

    table = Table(title="recorded episodes", caption="1 file")
    table.add_column("file")
    table.add_column("[bold]kept[/]")
    table.add_row("a.mcap", "[green]3[/]")
    assert plain_lines(table) == ["recorded episodes", "file\tkept", "a.mcap\t3", "1 file"]


def test_the_panel_clock_counts_from_the_reset(capsys):
    assert main(["teleop", "--source", "demo", "--task", "none", "--headless", "--duration", "0.5"]) == 0
    clock = float(capsys.readouterr().out.split("t=")[1].split("s")[0])
    assert 0.4 <= clock <= 0.6  # not the backend's own clock (the CAN bus's is its uptime)


def test_plurals():
    assert [plural(0, "file"), plural(1, "file"), plural(2, "try", "tries")] == ["0 files", "1 file", "2 tries"]


def test_plain_is_forced_by_the_flag(capsys, monkeypatch):
    import sys as _sys

    monkeypatch.setattr(_sys.stdout, "isatty", lambda: True)  # as on a terminal
    assert main(["replay", "--info", str(DEMOS / "spin")]) == 0
    assert BOXES.search(capsys.readouterr().out)  # a terminal gets the rich table
    assert main(["--plain", "replay", "--info", str(DEMOS / "spin")]) == 0
    out = capsys.readouterr().out
    assert not BOXES.search(out) and out.splitlines()[1].startswith("file\ttask\t")
