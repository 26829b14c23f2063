"""``dime record`` as functions: the teleop loop with a :class:`~dime_cli.episodes.recorder.Recorder` attached.

:class:`EpisodeLogger` hooks into a :class:`TeleopSession` and sends every stream to the recorder: joint states at
the control rate, and per camera frame the camera image, landmarks, targets, measured fingertips, the object pose,
the task status, and a rendered robot image at 5 Hz (the paper's robot image; VINN learns from it). The writer
samples the 5 Hz (state, action) transitions and applies the 2 cm filter itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
from rich.console import Console
from rich.table import Table

from dime_cli import interrupts
from dime_cli.console import console as shared_console
from dime_cli.console import live, plural
from dime_cli.episodes.recorder import (
    EpisodeMeta,
    EpisodeSummary,
    Recorder,
    TeeRecorder,
    encode_jpeg,
    episode_path,
)
from dime_cli.episodes.recovery import find_incomplete
from dime_cli.episodes.writer import EpisodeWriter
from dime_cli.errors import DimeError, SafetyError
from dime_cli.outputs import output_folder
from dime_cli.rates import TARGET_HZ
from dime_cli.render import ROBOT_IMAGE_QUALITY, Renderer, check_quality, has_display
from dime_cli.teleop.keys import DISCARD, HINT, QUIT, SAVE, START, KeyReader
from dime_cli.teleop.session import FrameResult, TeleopConfig, TeleopSession
from dime_cli.teleop.status import render_panel

if TYPE_CHECKING:
    from dime_cli.teleop.live import FoxgloveLive


@dataclass
class RecordConfig:
    """Options of ``dime record`` beyond the teleop ones."""

    out: Path = Path("episodes")
    """Folder for the episode files (created if missing)."""
    count: int = 1
    """Episodes to record (each reset with seed, seed + 1, ...)."""
    operator: str = "human"
    """Who drove the hand, written to the episode's metadata (``human``; scripted episodes come from
    ``dime_cli.learn.record.record_scripted``)."""
    robot_image_hz: float = 5.0
    """Rate of the rendered robot image (the paper records it with each 5 Hz transition)."""
    robot_image_size: tuple[int, int] = (128, 128)
    """Size (width, height) of the robot image."""
    robot_image_quality: str = ROBOT_IMAGE_QUALITY
    """Render look of the robot image (``full``, ``smooth`` or ``flat``), written to the episode's metadata."""
    camera_jpeg_quality: int = 80
    """JPEG quality of the stored camera frames."""
    max_seconds: float | None = None
    """End an episode after this long (backend time); None: the task's own time limit."""

    def __post_init__(self) -> None:
        check_quality(self.robot_image_quality, "robot_image_quality")


class EpisodeLogger:
    """Sends a session's streams to a recorder; times are backend seconds since the episode start."""

    def __init__(self, session: TeleopSession, recorder: Recorder, config: RecordConfig) -> None:
        self.session, self.recorder, self.config = session, recorder, config
        self.origin = session.reset_stamp  # episode time 0: the seeded reset it starts from
        self.renderer = (
            Renderer(session.model, *config.robot_image_size, camera="side", quality=config.robot_image_quality)
            if config.robot_image_hz > 0
            else None
        )
        self._next_image = 0.0

    def attach(self) -> None:
        self.session.state_hooks.append(self.on_state)
        self.session.frame_hooks.append(self.on_frame)

    def detach(self) -> None:
        """Unhook from the session (idempotent)."""
        if self.on_state in self.session.state_hooks:
            self.session.state_hooks.remove(self.on_state)
        if self.on_frame in self.session.frame_hooks:
            self.session.frame_hooks.remove(self.on_frame)
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None

    def on_state(self, state) -> None:
        self.recorder.log_joint_state(state.stamp - self.origin, state)

    def on_frame(self, session: TeleopSession, result: FrameResult) -> bool:
        with session.timer.time("record"):
            rec = self.recorder
            # Targets at the control step where they took effect; measurements when they were measured, so a
            # replay of the targets reproduces the run exactly.
            t_in, t = result.target_stamp - self.origin, result.stamp - self.origin
            if result.frame.image is not None:
                rec.log_camera(t_in, encode_jpeg(result.frame.image, self.config.camera_jpeg_quality))
            rec.log_landmarks(t_in, result.landmarks)
            rec.log_targets(t_in, result.targets)
            rec.log_fingertips(t, result.fingertips)
            status = result.task_status
            if status is not None:
                obj = status.state
                with session.lock:  # the learners' object point (the marked prong for spin)
                    position = session.task.object_position(session.sim.data)
                rec.log_object(t, position, obj.quat, obj.angle)
                rec.log_status(
                    t,
                    {
                        "reward": status.rewards["total"],
                        "terms": status.rewards,
                        "success": status.success,
                        "dropped": status.dropped,
                        "time": status.time,
                    },
                )
            if self.renderer is not None and t >= self._next_image:
                self._next_image = t + 1.0 / self.config.robot_image_hz
                with session.lock:
                    self.renderer.update(session.sim.data)
                rgb = self.renderer.draw()
                rec.log_robot_image(t, encode_jpeg(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)))
        return False


def _meta(session: TeleopSession, config: RecordConfig, seed: int) -> EpisodeMeta:
    from dime_cli.retarget.calibration import default_profile_path

    tc = session.config
    profile = Path(tc.profile) if tc.profile else default_profile_path(session.desc.name)
    options = session.task.options() if session.task is not None else {}
    return EpisodeMeta(
        task=session.task.name if session.task is not None else "none",  # a variant's options are in task_options
        task_options=options,
        seed=seed,
        operator=config.operator,
        calibration=profile.stem,
        calibration_file=profile,
        backend=tc.backend,
        hand=session.desc.name,
        joint_names=session.desc.joint_names,
        camera_hz=session.source.fps or TARGET_HZ,
        source=tc.source,
        retargeter=tc.retargeter,
        clock_origin=session.reset_stamp,
        robot_image_quality=config.robot_image_quality if config.robot_image_hz > 0 else "",
    )


def _outcome(
    session: TeleopSession, stopped_by_operator: bool, hit_max_seconds: bool = False, interrupted: bool = False
) -> dict:
    status = session.last_task_status
    if interrupted:  # Ctrl-C: kept, and marked so that nobody takes it for a finished demonstration
        return {"status": "interrupted", "success": False}
    ended = "operator" if stopped_by_operator else "max_seconds" if hit_max_seconds else "source_end"
    if status is None:
        return {"status": ended, "success": False}
    kind = "success" if status.success else "dropped" if status.dropped else "timeout" if status.timed_out else ended
    return {
        "status": kind,
        "success": bool(status.success),
        "dropped": bool(status.dropped),
        "duration_s": round(status.time, 3),
        "reward": status.rewards["total"],
        "angle_deg": round(math.degrees(status.state.angle), 2),
    }


def start_live_view(session: TeleopSession, console: Console) -> FoxgloveLive | None:
    """The Foxglove live view the session's config asks for (``--foxglove``), or None."""
    config = session.config
    if config.foxglove_port is None:
        return None
    from dime_cli.teleop.live import FoxgloveLive

    server = FoxgloveLive(session.desc.joint_names, port=config.foxglove_port, host=config.foxglove_host)
    console.print(f"Foxglove live view on [bold]{server.url}[/] (layout: docs/foxglove-layout.json)")
    return server


def record_episodes(
    teleop: TeleopConfig, config: RecordConfig, console: Console | None = None, keys: KeyReader | None = None
) -> list[EpisodeSummary]:
    """Record ``config.count`` episodes; each ends on success, drop, timeout, ``max_seconds``, the source's end, or
    the operator's key (s saves now, d discards, q quits). With a terminal or a viewer, each episode waits for space
    to start, so the operator can get ready while the hand already follows them."""
    console = console or shared_console()
    if teleop.task is None:
        raise DimeError("dime record needs a task (--task flip, spin or rotate)")
    out = output_folder(config.out)
    for part in find_incomplete(out):
        console.print(
            f"[yellow]warning:[/] {part} is an interrupted episode; recover it with `dime replay --repair {part}`"
        )
    teleop.stop_when_done = True
    summaries: list[EpisodeSummary] = []
    keys = keys or KeyReader(enabled=False if teleop.headless else None)
    with keys, TeleopSession(teleop) as session:
        foxglove = start_live_view(session, console)
        viewer = None
        if not teleop.headless and has_display():
            from dime_cli.teleop.app import Viewer

            viewer = Viewer(session, key_callback=keys.viewer_callback)
        interactive = keys.interactive or viewer is not None
        video = None
        if teleop.out is not None:  # --video: the side-by-side view of the whole run, episodes and pauses alike
            from dime_cli.teleop.app import SideBySide

            video = SideBySide(session, Path(teleop.out), teleop.view_size)
            session.frame_hooks.append(video)
        ok = False
        try:
            for i in range(config.count):
                title = f"dime record {i + 1}/{config.count}"
                summary, action = _record_one(session, config, i, title, console, keys, viewer, interactive, foxglove)
                if summary is not None:
                    summaries.append(summary)
                    console.print(
                        f"episode {i + 1}/{config.count}: [bold]{summary.status}[/] {summary.duration:.1f} s,"
                        f" {summary.frames_kept}/{plural(summary.frames_raw, 'transition')} kept -> {summary.path}"
                    )
                if action == QUIT:
                    break
                if session.source_ended:
                    if i + 1 < config.count:
                        console.print("[yellow]the source ended: no more episodes to record[/]")
                    break
            ok = True
        except KeyboardInterrupt:
            ok = True  # Ctrl-C keeps the video filmed so far, as it keeps the episode
            raise
        finally:
            if video is not None:
                written = video.close(ok)
                if written is not None:
                    console.print(f"wrote [bold]{written}[/]")
            if viewer is not None:
                viewer.close(True)
            if foxglove is not None:
                foxglove.close()
    console.print(summary_table(summaries))
    return summaries


def _record_one(
    session: TeleopSession,
    config: RecordConfig,
    i: int,
    title: str,
    console: Console,
    keys: KeyReader,
    viewer,
    interactive: bool,
    foxglove: FoxgloveLive | None = None,
) -> tuple[EpisodeSummary | None, str | None]:
    seed = session.config.seed if i == 0 else session.config.seed + 1
    session.config.seed = seed
    session.reset()
    action: list[str | None] = [None]
    status = session.status

    with live(render_panel(status, session.timer, title), console, refresh_per_second=4, transient=True) as view:

        def hook(wanted: set[str]):
            def on_frame(s: TeleopSession, r: FrameResult) -> bool:
                if viewer is not None and viewer(s, r):
                    action[0] = QUIT
                got = keys.poll()
                if got in wanted:
                    action[0] = got
                if r.status.frame % 5 == 0:
                    view.update(render_panel(s.status, s.timer, title))
                return action[0] is not None

            return on_frame

        if interactive:
            status.extra = {"episode": f"{i + 1}/{config.count}  seed {seed}: press space to start", "keys": HINT}
            try:
                session.run(hook({START, QUIT}))
            except KeyboardInterrupt:
                interrupts.note()
                action[0] = QUIT
            if action[0] != START:
                return None, QUIT
            action[0] = None
            session.reset()  # the episode starts from the seeded reset, so that replay can reproduce it
        writer = EpisodeWriter(episode_path(config.out, session.config.task), _meta(session, config, seed))
        if foxglove is not None:
            foxglove.restart()
        logger = EpisodeLogger(session, TeeRecorder(writer, foxglove) if foxglove is not None else writer, config)
        logger.attach()
        start = session.backend.read().stamp

        hit_max = [False]

        def too_long() -> bool:
            hit_max[0] = config.max_seconds is not None and session.backend.read().stamp - start > config.max_seconds
            return hit_max[0]

        status.extra = {"episode": f"{i + 1}/{config.count}  seed {seed}: RECORDING", "keys": HINT}
        interrupted = False
        try:
            session.run(hook({SAVE, DISCARD, QUIT}), should_stop=too_long)
        except KeyboardInterrupt:
            action[0] = QUIT
            interrupted = True
        except SafetyError as exc:  # the hand was stopped (a watchdog): keep what was recorded, readable, then stop
            logger.detach()
            kept = writer.close({"status": "safety_stop", "success": False, "reason": str(exc)})
            console.print(f"episode {i + 1}: [bold]stopped by a safety check[/] -> {kept.path}")
            raise
        finally:
            logger.detach()
    if action[0] == DISCARD:
        writer.discard()
        console.print(f"episode {i + 1}: discarded")
        return None, DISCARD
    summary = writer.close(_outcome(session, action[0] is not None, hit_max[0], interrupted))
    if interrupted:
        interrupts.note(f"{summary.path} (interrupted)")
    return summary, action[0]


def summary_table(summaries: list[EpisodeSummary]) -> Table:
    """The end-of-run table of recorded episodes."""
    table = Table(title="recorded episodes")
    for col in ("file", "outcome", "duration s", "transitions (kept/5 Hz)", "size KiB"):
        table.add_column(col)
    for s in summaries:
        table.add_row(
            s.path.name, s.status, f"{s.duration:.1f}", f"{s.frames_kept}/{s.frames_raw}", f"{s.size / 1024:.0f}"
        )
    ok = sum(s.status == "success" for s in summaries)
    table.caption = f"{ok}/{len(summaries)} successful"
    return table
