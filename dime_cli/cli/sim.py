"""``dime sim``: run a task scene with the hand holding its posture, or describe the scene (``--info``)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import typer
from rich.table import Table

# Imported before anything that imports mujoco: it picks EGL for offscreen rendering where no display exists.
from dime_cli.cli import app
from dime_cli.cli import options as o
from dime_cli.cli.argv import parse_options
from dime_cli.console import plural
from dime_cli.console import stdout as console
from dime_cli.hand.description import load_hand
from dime_cli.rates import CONTROL_HZ


@app.command()
def sim(
    task: str = o.task_option(),
    seed: int = typer.Option(0, "--seed", help="Reset seed: the object's initial pose (the same seed repeats)."),
    duration: float | None = typer.Option(
        None, "--duration", help="Simulated seconds to run [default: 5 headless, until the window closes]."
    ),
    headless: bool = typer.Option(False, "--headless", help="No window: run offscreen (with --out, render a video)."),
    out: Path | None = typer.Option(
        None, "--out", "-o", help="Write an mp4 of the run (no window: implies --headless)."
    ),
    hand: str = typer.Option("allegro_right", "--hand", help="Hand: allegro_right, allegro_left or a hand file."),
    camera: str = typer.Option("closeup", "--camera", help="Camera for --out: closeup, side or top."),
    width: int = typer.Option(640, "--width", help="Video width (pixels)."),
    height: int = typer.Option(480, "--height", help="Video height (pixels)."),
    fps: float = typer.Option(30.0, "--fps", help="Video frame rate (frames per simulated second)."),
    option: list[str] = typer.Option(
        [], "--option", help="Task option KEY=VALUE, repeatable (e.g. --option target_angle_deg=240); see --info."
    ),
    info: bool = typer.Option(
        False,
        "--info",
        help="Describe the scene (bodies, joints, object, rules, task options, the scripted operator's gait) and exit.",
    ),
) -> None:
    """Run a task scene with the hand holding its posture, in MuJoCo's viewer or headless."""
    from dime_cli.loop.sim import run_sim
    from dime_cli.tasks import make_task
    from dime_cli.tasks.sim import scene_info

    if not info:
        o.check_display(headless, out)
    desc = load_hand(hand)
    the_task = make_task(task, **parse_options(option))
    if info:
        _show_info(scene_info(the_task, desc, seed))
        return
    result = run_sim(
        the_task,
        desc,
        seed=seed,
        duration=duration,
        out=out,
        viewer=not headless and out is None,
        camera=camera,
        size=(width, height),
        fps=fps,
    )
    _show_result(result, desc.name)


def _vec(v: np.ndarray, scale: float = 1.0, digits: int = 4) -> str:
    return "(" + ", ".join(f"{x * scale:.{digits}g}" for x in v) + ")"


def _show_info(info: dict[str, Any]) -> None:
    table = Table(title=f"dime sim --task {info['task']} --info  ({info['hand']})", show_header=False)
    table.add_column("what", style="bold")
    table.add_column("value")
    lo, hi = info["object_bounds"]
    state = info["object_state"]
    table.add_row("success rule", info["success_rule"])
    for what, span in info["reset_ranges"].items():
        table.add_row(f"reset: {what}", f"{span} (uniform)")
    table.add_row("observed object", info["observation"])
    table.add_row("object", f"body '{info['object']}', {info['object_mass'] * 1000:.0f} g")
    table.add_row(
        "object bounds (m)",
        f"x {lo[0]:.4f} .. {hi[0]:.4f}, y {lo[1]:.4f} .. {hi[1]:.4f}, "
        f"z {lo[2]:.4f} .. {hi[2]:.4f}  (wrist frame, after the reset)",
    )
    table.add_row("object at reset", f"position {_vec(state.position)} m, quat {_vec(state.quat)}")
    table.add_row("palm centre (m)", f"{_vec(info['palm_centre'])}  (site 'palm_centre', wrist frame)")
    table.add_row("physics", f"timestep {info['timestep'] * 1e3:.4g} ms, control {CONTROL_HZ:g} Hz")
    table.add_row("bodies", ", ".join(info["bodies"]))
    table.add_row("joints", ", ".join(f"{n} ({k})" for n, k in info["joints"]))
    console.print(table)
    options = Table(title="task options (--option KEY=VALUE)")
    for col in ("option", "value", "meaning"):
        options.add_column(col)
    for name, (value, doc) in info["options"].items():
        options.add_row(name, str(value), doc)
    console.print(options)
    from dime_cli.learn.scripted import GAITS, gait_fields

    if info["task"] in GAITS:
        gait = Table(
            title="the scripted operator's gait (--gait KEY=VALUE in dime eval --policy scripted, dime record)"
        )
        for col in ("field", "default", "meaning"):
            gait.add_column(col)
        for name, (value, doc) in gait_fields(info["task"]).items():
            gait.add_row(name, str(value), doc)
        console.print(gait)


def _show_result(result: Any, hand: str) -> None:
    status = result.status
    table = Table(title=f"dime sim --task {result.task}  (seed {result.seed}, {hand})", show_header=False)
    table.add_column("what", style="bold")
    table.add_column("value")
    factor = result.sim_time / result.wall_time if result.wall_time > 0 else math.inf
    table.add_row(
        "ran",
        f"{result.sim_time:.2f} s simulated in {result.wall_time:.2f} s "
        f"({factor:.1f}x real time, {result.steps} control steps)",
    )
    success = ("[green]yes[/]" + f" at {result.first_success:.2f} s") if result.first_success is not None else "no"
    table.add_row("success", success)
    dropped = f"[red]yes[/] at {result.first_drop:.2f} s" if result.first_drop is not None else "no"
    table.add_row("dropped", dropped)
    table.add_row(
        "now",
        "solved"
        if status.success
        else ("dropped" if status.dropped else ("timed out" if status.timed_out else "in progress")),
    )
    table.add_row(
        "object", f"position {_vec(status.state.position)} m, angle {math.degrees(status.state.angle):.1f} deg"
    )
    table.add_row("rewards", ", ".join(f"{k} {v:+.3f}" for k, v in status.rewards.items()))
    if result.out is not None:
        table.add_row("video", f"{result.out} ({plural(result.frames, 'frame')})")
    console.print(table)
