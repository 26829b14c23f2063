"""``dime replay``: list, export, repair and replay recorded episodes."""

from __future__ import annotations

import math
from dataclasses import asdict
from pathlib import Path

import typer
from rich.table import Table

from dime_cli.cli import app
from dime_cli.cli import options as o
from dime_cli.cli.argv import parse_size
from dime_cli.console import plural, print_json
from dime_cli.console import stdout as console
from dime_cli.errors import DimeError


@app.command()
def replay(
    path: Path = typer.Argument(..., help="An episode (.mcap); with --info or --export also a folder of episodes."),
    info: bool = typer.Option(
        False,
        "--info",
        help="List the episode(s): task, duration, transitions before and "
        "after the 2 cm filter, success, operator, size.",
    ),
    as_json: bool = typer.Option(False, "--json", help="With --info (or a replay): print JSON instead of a table."),
    export: str | None = typer.Option(
        None,
        "--export",
        help="Export the filtered transitions: npz (numpy) or lerobot (LeRobotDataset v3 folder; needs pyarrow).",
    ),
    out: Path | None = typer.Option(
        None,
        "--out",
        "-o",
        help="Export: the .npz file or LeRobot folder. Replay: render the replay to this mp4 (with --headless).",
    ),
    threshold: float | None = typer.Option(
        None,
        "--threshold",
        help="Export: re-apply the transition filter at "
        "this summed fingertip displacement (m) instead of the recorded one (0: keep every transition).",
    ),
    repair: bool = typer.Option(
        False,
        "--repair",
        help="Write a finalized copy of a truncated episode (NAME.mcap "
        "beside NAME.mcap.part); the original is not modified.",
    ),
    speed: float = typer.Option(
        1.0, "--speed", help="With --realtime: playback speed against the recorded timing (2: twice as fast)."
    ),
    realtime: bool | None = o.REALTIME,
    headless: bool = o.HEADLESS,
    backend: str = typer.Option(
        "mujoco", "--backend", "-b", help="mujoco (simulated, from the recorded seed) or can (the real hand)."
    ),
    can_interface: str = typer.Option("pcan", "--can-interface", help="CAN: pcan, socketcan or virtual (emulator)."),
    can_channel: str | None = typer.Option(None, "--can-channel", help="CAN channel (default per interface)."),
    view_size: str = typer.Option(
        "480x360", "--view-size", metavar="WxH", help="Size of the --out video (30 fps, the camera rate)."
    ),
) -> None:
    """Replay an episode's fingertip targets through the controller and check the outcome matches the recording.

    Examples: `dime replay --info episodes/`; `dime replay episodes/rotate-....mcap --headless` (lockstep, as fast
    as it computes); `dime replay --export npz episodes/ --out demos.npz`; `dime replay --repair episodes/x.mcap.part`.
    """
    modes = sum([info, export is not None, repair])
    if modes > 1:
        raise DimeError("use one of --info, --export, --repair at a time")
    if info:
        _info(path, as_json)
    elif export is not None:
        _export(path, export, out, threshold)
    elif repair:
        _repair(path)
    else:
        if realtime is None:  # the real hand paces itself; the simulated one runs in lockstep
            from dime_cli.control.backend import BACKENDS

            realtime = BACKENDS.get(backend).paces_itself
        if not path.is_file():
            raise DimeError(f"{path}: no such episode file (.mcap)")
        o.check_display(headless, out)
        _replay(
            path,
            speed if realtime else 0.0,
            headless,
            out,
            backend,
            can_interface,
            can_channel,
            as_json,
            parse_size(view_size),
        )


def _info(path: Path, as_json: bool) -> None:
    from dime_cli.episodes.info import list_episodes

    rows = list_episodes(path)
    if as_json:
        print_json([r.to_json() for r in rows])
    else:
        table = Table(title=f"episodes in {path}", caption_justify="left")
        table.add_column("file", overflow="fold", ratio=3)
        for col in ("task", "s", "5 Hz", "kept", "success", "outcome", "operator", "KiB"):
            table.add_column(col, justify="right" if col in ("s", "5 Hz", "kept", "KiB") else "left", no_wrap=True)
        for r in rows:
            ok = "" if r.success is None else ("[green]yes[/]" if r.success else "[red]no[/]")
            status = {"truncated": "[yellow]truncated[/]", "unreadable": "[red]unreadable[/]"}.get(r.status, r.status)
            status = "repaired" if r.repaired else status
            table.add_row(
                r.file,
                r.task,
                f"{r.duration:.1f}",
                str(r.frames_raw),
                str(r.frames_kept),
                ok,
                status,
                r.operator,
                f"{r.size / 1024:.0f}",
            )
        good = [r for r in rows if r.status != "unreadable" and (r.repaired or r.status != "truncated")]
        cut = [r for r in rows if r.status == "truncated" and not r.repaired]
        table.caption = (
            f"{plural(len(rows), 'file')}, {sum(r.success is True for r in good)}/{len(good)} finished "
            f"successfully, {plural(sum(r.frames_kept for r in good), 'transition')} kept"
            + (
                f"; {len(cut)} truncated with {plural(sum(r.frames_kept for r in cut), 'transition')} "
                "(dime replay --repair recovers them)"
                if cut
                else ""
            )
        )
        console.print(table)
        for r in rows:
            if r.error:
                console.print(f"[yellow]{r.file}[/]: {r.error}", highlight=False, soft_wrap=True)
    bad = [r for r in rows if r.status == "unreadable"]
    if bad:
        raise DimeError(bad[0].error if len(bad) == 1 else f"{len(bad)} unreadable episode files under {path}")


def _export(path: Path, kind: str, out: Path | None, threshold: float | None) -> None:
    if out is None:
        raise DimeError("--export needs --out (an .npz file, or a folder for lerobot)")
    if threshold is not None and not (math.isfinite(threshold) and threshold >= 0):
        raise DimeError(f"--threshold must be a distance >= 0 m, got {threshold}")
    if kind == "npz":
        from dime_cli.episodes.export import export_npz

        result = export_npz(path, out, threshold=threshold)
    elif kind == "lerobot":
        from dime_cli.episodes.lerobot import export_lerobot

        result = export_lerobot(path, out, threshold=threshold)
    else:
        raise DimeError(f"--export must be npz or lerobot, got {kind!r}")
    for line in result.skipped:
        console.print(f"[yellow]skipped[/] {line}", highlight=False, soft_wrap=True)
    console.print(
        f"exported {plural(result.samples, 'transition')} from {plural(result.episodes, 'episode')} -> {result.out}"
    )


def _repair(path: Path) -> None:
    from dime_cli.episodes.recovery import is_truncated, repair, scan

    if not is_truncated(path) and scan(path).stopped == "":  # footer present and every chunk passes its CRC
        raise DimeError(f"{path}: is a complete episode; nothing to repair")
    out, found = repair(path)
    span = 0.0 if found.first_log_time is None else (found.last_log_time - found.first_log_time) / 1e9
    console.print(
        f"recovered {found.messages} messages ({span:.1f} s, {found.chunks} chunks; "
        f"{found.lost_bytes} bytes after the last complete chunk dropped) -> {out}"
    )
    console.print(f"[dim]{path} is unchanged; delete it once you have checked {out.name}[/]")


def _replay(
    path: Path,
    speed: float,
    headless: bool,
    out: Path | None,
    backend: str,
    can_interface: str,
    can_channel: str | None,
    as_json: bool,
    size: tuple[int, int] = (480, 360),
) -> None:
    from dime_cli.loop.replay import ReplayConfig, replay_episode

    config = ReplayConfig(
        backend=backend,
        speed=speed,
        headless=headless or out is not None,
        out=out,
        size=size,
        can_interface=can_interface,
        can_channel=can_channel,
    )
    r = replay_episode(path, config)
    if as_json:
        print_json(asdict(r) | {"match": r.match})
    else:
        table = Table(title=f"replay of {r.path.name} on {r.backend}")
        table.add_column("")
        table.add_column("recorded")
        table.add_column("replayed")
        table.add_row("success", _yn(r.recorded_success), _yn(r.replayed_success))
        table.add_row("dropped", _yn(r.recorded_dropped), _yn(r.replayed_dropped))
        table.add_row("time to success s", _num(r.recorded_time_to_success), _num(r.replayed_time_to_success))
        table.add_row(
            "fingertip deviation mm", "", f"max {r.tip_error_max * 1e3:.3f}, mean {r.tip_error_mean * 1e3:.3f}"
        )
        if r.replayed_success is not None:  # replayed in the task scene: the object is there to compare
            table.add_row("object deviation mm", "", f"max {r.object_error_max * 1e3:.3f}")
        table.caption = (
            f"task {r.task}, seed {r.seed}, {r.duration:.2f} s, {r.steps} control steps, "
            f"{r.targets} targets, {r.wall_time:.1f} s wall" + (f", video {r.video}" if r.video else "")
        )
        console.print(table)
        verdict = {
            True: "[green]outcome matches the recording[/]",
            False: "[red]outcome differs from the recording[/]",
            None: "[dim]no task outcome to compare on this backend[/]",
        }[r.match]
        console.print(verdict)
    if r.match is False:
        raise typer.Exit(1)


def _yn(v: bool | None) -> str:
    return "" if v is None else ("yes" if v else "no")


def _num(v: float | None) -> str:
    return "" if v is None else f"{v:.2f}"
