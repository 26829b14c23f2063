"""Record scripted demonstrations: the task's scripted operator drives the simulated hand and every stream goes to
the same :class:`~dime_cli.episodes.writer.EpisodeWriter` a teleoperated episode uses (``operator=scripted``).

Per 30 Hz frame: the fingertip targets; per frame (or at ``state_hz``): the measured fingertips, the object pose and
the task status; per control period (or at ``joint_state_hz``): the joint state; at ``robot_image_hz``: the robot
image from the ``side`` camera; at ``tf_hz``: ``/tf``. The writer samples the paper's 5 Hz transitions and applies
the 2 cm filter itself.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from dime_cli import interrupts
from dime_cli.episodes.recorder import EpisodeMeta, EpisodeSummary, encode_jpeg, episode_path
from dime_cli.episodes.writer import EpisodeWriter, WriterConfig
from dime_cli.learn.rollout import SimConfig, TaskSim
from dime_cli.learn.scripted import ScriptedPolicy, gait_params
from dime_cli.outputs import output_folder
from dime_cli.rates import CONTROL_HZ, TARGET_HZ, TRANSITION_HZ, steps_per
from dime_cli.render import ROBOT_IMAGE_QUALITY, check_quality


@dataclass
class ScriptedRecordConfig:
    """How scripted episodes are recorded."""

    rate_hz: float = TARGET_HZ
    """Rate of the operator's fingertip targets (the camera rate of teleoperation)."""
    robot_image_hz: float = TRANSITION_HZ
    """Rate of the rendered robot image (0: none)."""
    jpeg_quality: int = 80
    """JPEG quality of the robot images (1-100; the bundled sets use 60: at 48 px the format's own tables are
    most of each image, so quality hardly changes how a learner sees it)."""
    robot_image_size: int = 128
    """Side of the square robot image (pixels), as ``dime record`` renders it."""
    robot_image_quality: str = ROBOT_IMAGE_QUALITY
    """Render look of the robot images (``full``, ``smooth`` or ``flat``: :data:`~dime_cli.render.RENDER_QUALITIES`),
    written to each episode's metadata as ``robot_image_quality``."""
    joint_state_hz: float = CONTROL_HZ
    """Rate of the logged joint states (the control rate; lower it for small bundled sets)."""
    state_hz: float | None = None
    """Rate of ``/hand/fingertips``, ``/object/pose`` and ``/task/status`` (None: every frame, ``rate_hz``). A
    divisor of ``rate_hz`` that is a multiple of the 5 Hz transitions (5, 10, 15, 30) logs the frames the
    transitions sample, so they do not change; lower it for small bundled sets."""
    tf_hz: float = TARGET_HZ
    """Rate of the ``/tf`` transforms for Foxglove's 3-D panel (0: none; lower it for small bundled sets)."""
    flush_interval: float = 2.0
    """Wall-clock seconds between the writer's chunk flushes (``WriterConfig.flush_interval``, what a kill -9 can
    lose). The simulation records several times faster than real time, so teleoperation's 0.25 s would cut small
    chunks that compress a third worse; a lost scripted episode is simply recorded again."""
    max_seconds: float | None = None
    """End an episode after this long (s); None: the task's time limit."""
    after_success_s: float = 0.0
    """Go on recording this long after the success (s), the operator carrying on with the gait (a drop or the time
    limit still ends the episode). A demonstration cut at the success instant ends on a transition whose action
    repeats its own target; a nearest-neighbour policy that arrives there a little short of the goal copies that
    "stay" forever. Spin needs it: its strokes are longer than the last few degrees to the goal."""
    successes_only: bool = False
    """Discard unsuccessful episodes and go on (new seeds) until ``count`` successes (at most 3 x count tries)."""
    gait: dict[str, Any] = field(default_factory=dict)
    """Parameters of the task's gait that differ from its defaults (fields of its ``Gait`` class, checked by
    :func:`~dime_cli.learn.scripted.gait_params`; ``dime record --gait KEY=VALUE``); written to each episode's
    metadata as ``extra.gait`` (JSON) when given."""
    privileged: bool = False
    """The operator observes, and ``/object/pose`` logs, the object's exact position instead of the tracker's
    report (an ablation; the determinism test compares a replay's object with it)."""

    def __post_init__(self) -> None:
        check_quality(self.robot_image_quality, "robot_image_quality")


Progress = Callable[[int, EpisodeSummary], None]
"""Called after each episode with (index, summary)."""


def record_scripted(
    task: str,
    count: int,
    out: Path,
    seed: int = 0,
    options: dict[str, Any] | None = None,
    config: ScriptedRecordConfig | None = None,
    progress: Progress | None = None,
) -> list[EpisodeSummary]:
    """Record ``count`` scripted episodes of ``task`` (seeds seed, seed+1, ...) into ``out``; returns summaries."""
    config = config or ScriptedRecordConfig()
    gait_params(task, config.gait)  # bad parameters fail before the folder is made
    out = output_folder(out)
    sim = TaskSim(
        task,
        options,
        SimConfig(action_hz=config.rate_hz, privileged=config.privileged, image_quality=config.robot_image_quality),
    )
    summaries: list[EpisodeSummary] = []
    tries = 3 * count if config.successes_only else count
    try:
        for i in range(tries):
            if len(summaries) == count:
                break
            summary = _record_one(sim, seed + i, out, config)
            if summary is None:
                continue
            summaries.append(summary)
            if progress is not None:
                progress(i, summary)
            if summary.status == "interrupted":
                interrupts.note(f"{summary.path} (interrupted)")
                break
    except KeyboardInterrupt:  # between two episodes: nothing was being written
        interrupts.note()
    finally:
        sim.close()
    return summaries


def _record_one(sim: TaskSim, seed: int, out: Path, config: ScriptedRecordConfig) -> EpisodeSummary | None:
    obs = sim.reset(seed)
    assert sim.task is not None
    origin = sim.origin
    meta = EpisodeMeta(
        task=sim.task_name,
        task_options=sim.task.options(),
        seed=seed,
        operator="scripted",
        calibration="",
        backend=sim.config.backend.name,
        hand=sim.desc.name,
        joint_names=sim.desc.joint_names,
        camera_hz=config.rate_hz,
        source=f"scripted:{sim.task_name}",
        retargeter="scripted",
        clock_origin=origin,
        robot_image_quality=config.robot_image_quality if config.robot_image_hz > 0 else "",
        extra={"gait": json.dumps(config.gait, sort_keys=True)} if config.gait else {},
    )
    writing = WriterConfig(
        tf_hz=config.tf_hz, flush_interval=config.flush_interval, fsync_interval=2 * config.flush_interval
    )
    writer = EpisodeWriter(episode_path(out, sim.task_name), meta, writing)
    policy = ScriptedPolicy(sim.task_name, config.rate_hz, config.gait)
    every = steps_per(config.joint_state_hz)
    count = [0]

    def on_state(state: Any) -> None:
        if count[0] % every == 0:
            writer.log_joint_state(state.stamp - origin, state)
        count[0] += 1

    sim.state_hooks.append(on_state)
    next_image = next_state = 0.0
    state_period = 1.0 / (config.state_hz or config.rate_hz)
    limit = config.max_seconds
    success_at: float | None = None
    interrupted = False
    try:
        while True:
            t = sim.backend.read().stamp - origin
            if t >= next_state - 1e-9:
                next_state = t + state_period
                _log_frame(writer, sim, t, obs.object_position)
            if config.robot_image_hz > 0 and t >= next_image - 1e-9:
                next_image = t + 1.0 / config.robot_image_hz
                rgb = sim.robot_image(config.robot_image_size)
                writer.log_robot_image(t, encode_jpeg(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), config.jpeg_quality))
            targets = policy.act(obs)
            writer.log_targets(t, targets)
            status = sim.step(targets, stop_on_done=config.after_success_s <= 0)
            obs = sim.observe()
            if status.success and success_at is None:
                success_at = status.time
            carry_on = success_at is not None and status.time < success_at + config.after_success_s - 1e-9
            ended = status.dropped or status.timed_out or (success_at is not None and not carry_on)
            if ended or (limit is not None and status.time >= limit):
                _log_frame(writer, sim, sim.backend.read().stamp - origin, obs.object_position)
                break
    except KeyboardInterrupt:  # Ctrl-C: the episode so far is kept, marked interrupted
        interrupted = True
    except BaseException:
        writer.discard()
        raise
    finally:
        sim.state_hooks.remove(on_state)
    if interrupted:
        return writer.close({"status": "interrupted", "success": False})
    success = success_at is not None
    kind = "success" if success else "dropped" if status.dropped else "timeout"
    if config.successes_only and not success:
        writer.discard()
        return None
    outcome = {
        "status": kind,
        "success": success,
        "dropped": bool(status.dropped),
        "duration_s": round(status.time, 3),
        "reward": status.rewards["total"],
        "angle_deg": round(float(np.degrees(status.state.angle)), 2),
    }
    if success_at is not None:
        outcome["success_time_s"] = round(success_at, 3)
    return writer.close(outcome)


def _log_frame(writer: EpisodeWriter, sim: TaskSim, t: float, seen: np.ndarray) -> None:
    """One frame of state streams; the object pose is what the operator observed (the tracker's report, or the
    exact one with ``privileged``), as a real set-up records what its tracker reports."""
    status = sim.status
    assert status is not None
    writer.log_fingertips(t, sim.backend.fingertips())
    angle = status.state.angle if sim.task_name == "spin" else None
    writer.log_object(t, seen, status.state.quat, angle)
    writer.log_status(
        t,
        {
            "reward": status.rewards["total"],
            "terms": status.rewards,
            "success": status.success,
            "dropped": status.dropped,
            "time": status.time,
        },
    )
