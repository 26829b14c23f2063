"""``dime record``: teleoperation plus recording, one MCAP episode per demonstration."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

from dime_cli.cli import app
from dime_cli.cli import options as o
from dime_cli.cli.argv import parse_options
from dime_cli.errors import DimeError

if TYPE_CHECKING:
    from dime_cli.learn.record import ScriptedRecordConfig


@app.command()
def record(
    out: Path = typer.Option(Path("episodes"), "--out", "-o", help="Folder for the episode files (.mcap)."),
    count: int = typer.Option(1, "--count", "-n", min=1, help="Episodes to record (seeds seed, seed+1, ...)."),
    operator: str = typer.Option(
        "human",
        "--operator",
        help="human (teleoperated from --source) or scripted "
        "(the task's scripted operator: no camera, the learn extra's demonstrations).",
    ),
    max_seconds: float | None = typer.Option(
        None, "--max-seconds", help="End an episode after this long (default: the task's 60 s limit)."
    ),
    robot_image_hz: float = typer.Option(5.0, "--robot-image-hz", help="Rate of the rendered robot image (0: none)."),
    robot_image_size: int = typer.Option(
        128, "--robot-image-size", min=16, help="Side of the square robot image (pixels)."
    ),
    robot_image_quality: str = typer.Option(
        "full",
        "--robot-image-quality",
        help="Render look of the robot image: full (shadows, reflection, multisampling), smooth (multisampling "
        "only; about 0.3x the cost on a CPU) or flat (none; about 0.16x). Written to the episode; an image policy "
        "trained on it renders the same look. VINN learned less from smooth and flat images (docs/learning.md).",
    ),
    joint_state_hz: float | None = typer.Option(
        None,
        "--joint-state-hz",
        help="Scripted operator: rate of the logged joint states (default: every control period, 300 Hz).",
    ),
    state_hz: float | None = typer.Option(
        None,
        "--state-hz",
        help="Scripted operator: rate of the logged "
        "fingertips, object pose and task status (default: every frame, 30 Hz).",
    ),
    tf_hz: float | None = typer.Option(
        None, "--tf-hz", help="Scripted operator: rate of the /tf transforms (default 30; 0: none)."
    ),
    flush_interval: float | None = typer.Option(
        None,
        "--flush-interval",
        min=0.1,
        help="Scripted operator: wall-clock seconds between chunk flushes (default 2; longer: one chunk per episode, "
        "smaller files, more lost to a kill -9).",
    ),
    jpeg_quality: int | None = typer.Option(
        None, "--jpeg-quality", min=1, max=100, help="Scripted operator: JPEG quality of the robot images (default 80)."
    ),
    after_success: float | None = typer.Option(
        None,
        "--after-success",
        help="Scripted operator: go on recording "
        "this many seconds after the success (default 0; see "
        "docs/learning.md).",
    ),
    successes_only: bool = typer.Option(
        False,
        "--successes-only",
        help="Scripted operator: discard failed episodes and go on with new seeds until --count successes.",
    ),
    gait: list[str] = o.GAIT,
    video: Path | None = typer.Option(
        None,
        "--side-by-side",
        metavar="FILE.mp4",
        help="Human operator: also write the side-by-side view (camera | rendered hand) of the whole run to this "
        "mp4 (implies --headless).",
    ),
    view_size: str = o.VIEW_SIZE,
    source: str = o.SOURCE,
    task: str = o.RECORD_TASK,
    option: list[str] = o.TASK_OPTIONS,
    hand: str = o.HAND,
    backend: str = o.BACKEND,
    can_interface: str = o.CAN_INTERFACE,
    can_channel: str | None = o.CAN_CHANNEL,
    can_fault: str | None = o.CAN_FAULT,
    can_fault_after: float = o.CAN_FAULT_AFTER,
    dry_run: bool = o.DRY_RUN,
    retargeter: str = o.RETARGETER,
    profile: Path | None = o.PROFILE,
    hand_model: Path | None = o.HAND_MODEL,
    keypoint_runtime: str = o.KEYPOINT_RUNTIME,
    foxglove: int | None = o.FOXGLOVE,
    foxglove_host: str = o.FOXGLOVE_HOST,
    headless: bool = o.HEADLESS,
    seed: int = o.SEED,
    duration: float | None = o.DURATION,
    realtime: bool | None = o.REALTIME,
    rt_priority: int = o.RT_PRIORITY,
) -> None:
    """Record demonstrations: an episode ends on success, drop, timeout or the operator's key.

    Keys (terminal or viewer): space starts an episode, s saves it now, d discards it, q quits.
    Examples: `dime record --task rotate --source 0 --out episodes/`;
    `dime record --task rotate --source demo --headless --out episodes/`;
    `dime record --operator scripted --task rotate --count 30 --out episodes/`;
    `dime record --operator scripted --task spin --option target_noise_deg=20 --count 30 --out spin20/`.
    """
    from dime_cli.teleop.recording import RecordConfig, record_episodes

    if operator not in ("human", "scripted"):
        raise DimeError(f"--operator must be 'human' or 'scripted', got {operator!r}")
    from dime_cli.render import check_quality

    check_quality(robot_image_quality, "--robot-image-quality")
    config = o.teleop_config(
        source,
        task,
        hand,
        backend,
        can_interface,
        can_channel,
        dry_run,
        retargeter,
        profile,
        hand_model,
        headless,
        video,
        seed,
        duration,
        realtime,
        rt_priority,
        keypoint_runtime=keypoint_runtime,
        view_size=view_size,
        foxglove=foxglove,
        foxglove_host=foxglove_host,
        can_fault=can_fault,
        can_fault_after=can_fault_after,
        task_options=option,
    )
    scripted = {
        "--joint-state-hz": ("joint_state_hz", joint_state_hz),
        "--state-hz": ("state_hz", state_hz),
        "--tf-hz": ("tf_hz", tf_hz),
        "--jpeg-quality": ("jpeg_quality", jpeg_quality),
        "--flush-interval": ("flush_interval", flush_interval),
        "--after-success": ("after_success_s", after_success),
        "--successes-only": ("successes_only", successes_only or None),
        "--gait": ("gait", parse_options(gait, "centring=0.5", "--gait") or None),
    }
    if operator == "scripted":
        if video is not None:
            raise DimeError(
                "--side-by-side applies to --operator human only "
                "(`dime replay EPISODE --out FILE.mp4` films a recorded one)"
            )
        if config.task is None:
            raise DimeError("--operator scripted needs a task (--task " + ", ".join(o.task_choices(False)) + ")")
        from dime_cli.learn.record import ScriptedRecordConfig

        fields = {name: value for name, value in scripted.values() if value is not None}
        _record_scripted(
            config.task,
            config.task_options,
            count,
            out,
            seed,
            ScriptedRecordConfig(
                robot_image_hz=robot_image_hz,
                robot_image_size=robot_image_size,
                robot_image_quality=robot_image_quality,
                max_seconds=max_seconds,
                **fields,
            ),
        )
        return
    given = [flag for flag, (_, value) in scripted.items() if value is not None]
    if given:
        raise DimeError(f"{given[0]} applies to --operator scripted only")
    rec = RecordConfig(
        out=out,
        count=count,
        operator=operator,
        robot_image_hz=robot_image_hz,
        robot_image_size=(robot_image_size, robot_image_size),
        robot_image_quality=robot_image_quality,
        max_seconds=max_seconds,
    )
    record_episodes(config, rec)


def _record_scripted(
    task: str, options: dict[str, Any], count: int, out: Path, seed: int, cfg: ScriptedRecordConfig
) -> None:
    """The task's scripted operator in simulation (the learn extra's demonstrations): progress bar, success rate."""
    from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn

    from dime_cli.console import console as shared_console
    from dime_cli.console import progress
    from dime_cli.learn.record import record_scripted
    from dime_cli.teleop.recording import summary_table

    console = shared_console()
    with progress(
        TextColumn(f"scripted {task}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn("{task.fields[last]}"),
    ) as bar:
        job = bar.add_task("episodes", total=count, last="")
        summaries = record_scripted(
            task,
            count,
            out,
            seed=seed,
            options=options,
            config=cfg,
            progress=lambda i, s: bar.update(job, advance=1, last=f"{s.status} {s.path.name}"),
        )
    console.print(summary_table(summaries))
