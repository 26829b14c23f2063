"""Smoke tests of ``dime can ...`` against the in-process emulated hand."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from dime_cli.cli import main


def test_can_info_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["can", "info", "--interface", "virtual", "--channel", "cli-info", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["hand"] == "right" and out["serial"] == "EMU0001R"
    assert out["hardware_version"] == 0x0402 and out["hardware_major"] == 4
    assert len(out["joint_angles_deg"]) == 16 and out["joint_temperatures_c"] == [36.0] * 16


def test_can_info_table_left_hand(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["can", "info", "--interface", "virtual", "--channel", "cli-info-left", "--hand", "allegro_left"]) == 0
    out = capsys.readouterr().out
    assert "left" in out and "EMU0001L" in out and "thumb joints" in out


def test_can_hold_on_the_emulator(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["can", "hold", "--interface", "virtual", "--seconds", "0.6", "--pose", "home"]) == 0
    out = capsys.readouterr().out
    assert "held the home pose" in out and "control period median / p99" in out and "stalled joints" in out


def test_can_hold_dry_run_prints_frames(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["can", "hold", "--interface", "virtual", "--seconds", "0.1", "--dry-run"]) == 0
    err = capsys.readouterr().err
    assert "dry-run" in err and "torque thumb: pwm" in err and "servo off" in err


def test_can_monitor_demo(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["can", "monitor", "--interface", "virtual", "--demo", "--seconds", "0.5"]) == 0
    out = capsys.readouterr().out
    assert "0x080" in out and "0x18c" in out and "position" in out and "torque" in out
    assert "0 frames not from an Allegro hand" in out


def test_can_emulate_with_a_fault(tmp_path: Path) -> None:
    log = tmp_path / "emu.json"
    assert (
        main(
            [
                "can",
                "emulate",
                "--channel",
                "127.0.0.1:0",
                "--seconds",
                "0.3",
                "--fault",
                "silence",
                "--fault-after",
                "0.1",
            ]
            + ["--log", str(log)]
        )
        == 0
    )
    assert json.loads(log.read_text())["servo_on"] is False


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["can", "info", "--interface", "kvaser"],
            "CAN interface 'kvaser': expected one of pcan, socketcan, tcp, virtual",
        ),
        (["can", "hold", "--interface", "virtual", "--pose", "fist"], "--pose: expected current or home, got 'fist'"),
        (["can", "emulate", "--fault", "fire"], "--fault: expected one of silence, drop, stuck, malformed, bus-off"),
        (["can", "monitor", "--interface", "socketcan", "--demo"], "--demo: only with --interface virtual"),
    ],
)
def test_can_bad_options(argv: list[str], message: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_teleop_on_a_silenced_emulated_hand_stops_with_torques_off(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["teleop", "--backend", "can", "--can-interface", "virtual", "--task", "rotate", "--source", "demo"]
    argv += ["--headless", "--can-fault", "silence", "--can-fault-after", "0.5"]
    assert main(argv) == 3
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert "Traceback" not in err and len(lines) == 1
    assert re.fullmatch(
        r"error: CAN hand on virtual 127\.0\.0\.1:\d+: no joint positions from the ((index|middle|ring|thumb)(, )?)+ "
        r"finger\(s\) for \d+ ms \(limit 50 ms\); torques off, servo off",  # silenced mid-broadcast: some fingers
        lines[0],
    )


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--can-fault", "fire"], "--can-fault: expected one of silence, drop, stuck, malformed, bus-off, got 'fire'"),
        (
            ["--backend", "mujoco", "--can-fault", "drop"],
            "--can-fault: only with --backend can --can-interface virtual",
        ),
        (["--can-fault", "drop", "--can-fault-after", "-1"], "error: --can-fault-after: must be >= 0, got -1"),
    ],
)
def test_bad_fault_options(extra: list[str], message: str, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["teleop", "--source", "demo", "--headless", "--backend", "can", "--can-interface", "virtual", *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
