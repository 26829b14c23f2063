"""Shared option parsing: KEY=VALUE options, WIDTHxHEIGHT sizes and options whose value may be left out
(--foxglove [PORT])."""

from __future__ import annotations

import pytest

from dime_cli.cli import main
from dime_cli.cli.argv import fill_optional_values, parse_options, parse_size
from dime_cli.errors import DimeError


def test_optional_values_are_filled_in_only_where_missing() -> None:
    assert fill_optional_values(["teleop", "--foxglove"]) == ["teleop", "--foxglove", "8765"]
    assert fill_optional_values(["teleop", "--foxglove", "--headless"]) == [
        "teleop",
        "--foxglove",
        "8765",
        "--headless",
    ]
    assert fill_optional_values(["teleop", "--foxglove", "9000"]) == ["teleop", "--foxglove", "9000"]
    assert fill_optional_values(["teleop", "--", "--foxglove"]) == ["teleop", "--", "--foxglove"]


def test_options_read_json_then_python_literals_then_strings() -> None:
    got = parse_options(["a=3", "b=2.5", "c=true", "d=True", "e=[1, 2]", "f=(1, 2)", "g=lwr", "h=null", " i = 4 "])
    assert got == {"a": 3, "b": 2.5, "c": True, "d": True, "e": [1, 2], "f": (1, 2), "g": "lwr", "h": None, "i": 4}
    assert parse_options(["weights=1,1,1,2,1"]) == {"weights": (1, 1, 1, 2, 1)}
    for bad in ("k", "=3"):
        with pytest.raises(DimeError, match=rf"--option: expected KEY=VALUE \(e.g. k=3\), got '{bad}'"):
            parse_options([bad], "k=3")


def test_sizes() -> None:
    assert parse_size("640x480") == (640, 480) and parse_size("320X240") == (320, 240)
    with pytest.raises(DimeError, match=r"--view-size: expected WIDTHxHEIGHT in pixels \(e.g. 640x480\), got '640'"):
        parse_size("640")
    with pytest.raises(DimeError, match="must be even numbers from 16 to 3840, got 641x480"):
        parse_size("641x480")


def test_bad_values_exit_2_before_any_work(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["teleop", "--view-size", "big", "--headless"]) == 2
    assert "--view-size: expected WIDTHxHEIGHT" in capsys.readouterr().err
    assert main(["teleop", "--foxglove", "70000", "--headless"]) == 2
    assert "--foxglove: expected a port from 0 to 65535, got 70000" in capsys.readouterr().err
    assert main(["teleop", "--keypoint-runtime", "tpu", "--headless"]) == 2
    assert "--keypoint-runtime: expected one of auto, opencv, litert, got 'tpu'" in capsys.readouterr().err


def test_help_shows_no_bool_type_for_flags(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["teleop", "--help"]) == 0
    out = capsys.readouterr().out
    assert "--headless" in out and "<bool>" not in out and "[PORT]" in out
