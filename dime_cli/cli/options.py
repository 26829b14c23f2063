"""Typer options shared by ``dime teleop`` and ``dime record`` (one definition, one help text)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

from dime_cli.cli.argv import parse_options, parse_size
from dime_cli.errors import DimeError
from dime_cli.tasknames import task_names

if TYPE_CHECKING:
    from dime_cli.teleop.session import TeleopConfig


def task_choices(none: bool) -> list[str]:
    """What a ``--task`` accepts: every registered task and variant, and ``none`` where the hand may run alone."""
    return task_names() + (["none"] if none else [])


def check_task(none: bool) -> Callable[[Any], Any]:
    """A Typer callback refusing unknown task names with the complete list."""

    def check(value: Any) -> Any:
        if value is not None and value not in task_choices(none):
            raise typer.BadParameter(f"unknown task '{value}' (tasks: {', '.join(task_choices(none))})")
        return value

    return check


def task_option(default: str | None = "rotate", none: bool = False, help: str = "Task scene") -> Any:
    """The ``--task`` option: one spelling of tasks and variants (rotate180) in every command."""
    names = ", ".join(task_choices(none))
    extra = " (none: the hand alone)" if none else ""
    return typer.Option(default, "--task", "-t", callback=check_task(none), help=f"{help}: {names}{extra}.")


SOURCE = typer.Option(
    "demo",
    "--source",
    "-s",
    help="Webcam index (0), video file, image folder, landmark file "
    "(.npy / .jsonl), or 'demo' (a bundled landmark sequence: no camera needed).",
)
DATA = typer.Option(
    None,
    "--data",
    help="Demonstrations: a folder of .mcap episodes or an .npz export (default: the bundled scripted "
    "demonstrations of --task).",
)
TASK = task_option(none=True)
RECORD_TASK = task_option()
HAND = typer.Option("allegro_right", "--hand", help="Bundled hand (allegro_right, allegro_left) or a hand TOML file.")
BACKEND = typer.Option("mujoco", "--backend", "-b", help="mujoco (simulated hand) or can (the real Allegro hand).")
CAN_INTERFACE = typer.Option("pcan", "--can-interface", help="CAN interface: pcan, socketcan, or virtual (emulator).")
CAN_CHANNEL = typer.Option(
    None, "--can-channel", help="CAN channel, e.g. PCAN_USBBUS1 or can0 (default: the interface's usual one)."
)
RT_PRIORITY = typer.Option(
    0,
    "--rt-priority",
    min=0,
    max=99,
    help="SCHED_FIFO priority of the 300 Hz control "
    "process (needs root or an rtprio limit; 0: normal priority). Use it on a machine that "
    "drives a hand: it keeps the period p99 within 10% of 3.33 ms while perception runs.",
)
CAN_FAULT = typer.Option(
    None,
    "--can-fault",
    help="With --can-interface virtual: the emulated hand injects this fault "
    "(silence, drop, stuck, malformed or bus-off; see docs/can.md).",
)
CAN_FAULT_AFTER = typer.Option(
    1.0, "--can-fault-after", help="Seconds after the servo is switched on that --can-fault starts (0: at once)."
)
DRY_RUN = typer.Option(False, "--dry-run", help="CAN: print the frames that would be sent; send nothing.")
RETARGETER = typer.Option(
    "planar", "--retargeter", "-r", help="planar (the paper's calibrated map at a fixed height) or spatial (3-D)."
)
PROFILE = typer.Option(None, "--profile", "-p", help="Calibration profile (dime calibrate); default: the bundled one.")
HAND_MODEL = typer.Option(
    None,
    "--hand-model",
    help="MediaPipe hand_landmarker.task or a folder with its two "
    ".tflite files; default: $DIME_HAND_MODEL, else the models bundled with dime.",
)
KEYPOINT_RUNTIME = typer.Option(
    "auto",
    "--keypoint-runtime",
    help="Engine of the hand-keypoint model: opencv (OpenCV DNN, always installed), litert (the litert extra, "
    "3-4x faster on a CPU), or auto (litert when installed).",
)
HEADLESS = typer.Option(False, "--headless", help="No windows (for servers, CI, batch runs); --out implies it.")
OUT = typer.Option(None, "--out", "-o", help="Write the side-by-side view (camera | rendered hand) to this mp4.")
VIEW_SIZE = typer.Option(
    "480x360",
    "--view-size",
    metavar="WxH",
    help="Size of each half of the side-by-side video (camera | rendered hand), e.g. 640x480.",
)
FOXGLOVE = typer.Option(
    None,
    "--foxglove",
    metavar="[PORT]",
    help="Serve the live run to Foxglove (WebSocket, the episodes' topics and schemas) on PORT (8765 when "
    "omitted); open ws://127.0.0.1:PORT in Foxglove, layout: docs/foxglove-layout.json.",
)
FOXGLOVE_HOST = typer.Option(
    "127.0.0.1",
    "--foxglove-host",
    help="Address the --foxglove server binds to (0.0.0.0: every interface; anyone who can reach it sees the run).",
)
SEED = typer.Option(0, "--seed", help="Seed of the task's randomized reset.")
GAIT = typer.Option(
    [],
    "--gait",
    help="scripted: a parameter of the task's gait, KEY=VALUE (repeatable, e.g. --gait centring=0.5); its fields "
    "and defaults: dime sim --task T --info.",
)
TASK_OPTIONS = typer.Option(
    [],
    "--option",
    metavar="KEY=VALUE",
    help="Task option KEY=VALUE, repeatable (e.g. --option time_limit=60); the options and their defaults: "
    "dime sim --task T --info.",
)
DURATION = typer.Option(None, "--duration", help="Stop after this many seconds of source time.")
REALTIME = typer.Option(
    None,
    "--realtime/--lockstep",
    help="Pace the run to the wall clock (the default for a webcam and the CAN hand) or step it in lockstep, as "
    "fast as it computes (the default for files and the simulated hand), window or not.",
)


def check_display(headless: bool, out: Path | None) -> None:
    """Refuse a run that wants a window where there is no display (one rule for every command)."""
    from dime_cli.render import has_display

    if not headless and out is None and not has_display():
        from dime_cli.errors import DimeError

        raise DimeError("no display for the viewer: use --headless (with --out clip.mp4 to see the run)")


def teleop_config(
    source: str,
    task: str,
    hand: str,
    backend: str,
    can_interface: str,
    can_channel: str | None,
    dry_run: bool,
    retargeter: str,
    profile: Path | None,
    hand_model: Path | None,
    headless: bool,
    out: Path | None,
    seed: int,
    duration: float | None,
    realtime: bool | None,
    rt_priority: int = 0,
    *,
    keypoint_runtime: str = "auto",
    view_size: str = "480x360",
    foxglove: int | None = None,
    foxglove_host: str = "127.0.0.1",
    can_fault: str | None = None,
    can_fault_after: float = 1.0,
    task_options: list[str] | None = None,
) -> TeleopConfig:
    """A TeleopConfig from the shared options; ``task_options`` are ``--option KEY=VALUE`` strings, checked here
    against the task's config (a bad one fails before any camera, hand or file is opened)."""
    from dime_cli.teleop.session import TeleopConfig

    if foxglove is not None and not 0 <= foxglove <= 65535:
        raise DimeError(f"--foxglove: expected a port from 0 to 65535, got {foxglove}")
    if can_fault is not None:
        from dime_cli.can.defaults import FAULTS
        from dime_cli.errors import ConfigError

        if can_fault not in FAULTS:
            raise ConfigError(f"--can-fault: expected one of {', '.join(FAULTS)}, got {can_fault!r}")
        if backend != "can" or can_interface != "virtual":
            raise ConfigError("--can-fault: only with --backend can --can-interface virtual (the emulated hand)")
    scene = None if task.lower() == "none" else task
    options = parse_options(task_options or [], "time_limit=60")
    if options:
        if scene is None:
            raise DimeError("--option: task options need a task (--task " + ", ".join(task_choices(False)) + ")")
        from dime_cli.tasks import make_task

        make_task(scene, **options)  # a ConfigError naming the option
    return TeleopConfig(
        keypoint_runtime=keypoint_runtime,
        view_size=parse_size(view_size),
        foxglove_port=foxglove,
        foxglove_host=foxglove_host,
        source=source,
        task=scene,
        task_options=options,
        hand=hand,
        backend=backend,
        can_interface=can_interface,
        can_channel=can_channel,
        dry_run=dry_run,
        retargeter=retargeter,
        profile=str(profile) if profile else None,
        hand_model=str(hand_model) if hand_model else None,
        headless=headless or out is not None,
        out=out,
        seed=seed,
        duration=duration,
        realtime=realtime,
        rt_priority=rt_priority,
        can_fault=can_fault,
        can_fault_after=can_fault_after,
    )


def demonstrations(data: Path | None, task: str) -> Path:
    """Where demonstrations are read: ``--data``, or the bundled scripted set of the task (its registered name)."""
    if data is not None:
        return data
    from dime_cli.learn.benchmark import DATA_DIR
    from dime_cli.tasks import resolve_task

    return DATA_DIR / resolve_task(task)[0]
