"""``dime teleop``: drive the hand from one RGB camera (or a video / landmark file) with live feedback."""

from __future__ import annotations

from pathlib import Path

from dime_cli.cli import app
from dime_cli.cli import options as o


@app.command()
def teleop(
    source: str = o.SOURCE,
    task: str = o.TASK,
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
    view_size: str = o.VIEW_SIZE,
    foxglove: int | None = o.FOXGLOVE,
    foxglove_host: str = o.FOXGLOVE_HOST,
    headless: bool = o.HEADLESS,
    out: Path | None = o.OUT,
    seed: int = o.SEED,
    duration: float | None = o.DURATION,
    realtime: bool | None = o.REALTIME,
    rt_priority: int = o.RT_PRIORITY,
) -> None:
    """Teleoperate the hand: camera -> hand-keypoint model -> retargeting -> IK -> 300 Hz torque control.

    Examples: `dime teleop --source demo --headless --out demo.mp4` (no camera needed);
    `dime teleop --task rotate --source 0` (webcam, MuJoCo viewer);
    `dime teleop --backend can --can-interface pcan --can-channel PCAN_USBBUS1` (the real hand).
    """
    from dime_cli.teleop.app import run_teleop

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
        out,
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
    run_teleop(config)
