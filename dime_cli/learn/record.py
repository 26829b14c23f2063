"""Record scripted demonstrations: the task's scripted operator drives the simulated hand and every stream goes to
the same :class:`~dime_cli.episodes.writer.EpisodeWriter` a teleoperated episode uses (``operator=scripted``).

Per 30 Hz frame: the fingertip targets, the measured fingertips, the object pose and the task status; per control
period (or at ``joint_state_hz``): the joint state; at ``robot_image_hz``: the robot image from the ``side`` camera.
The writer samples the paper's 5 Hz transitions and applies the 2 cm filter itself.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from dime_cli.episodes.recorder import EpisodeMeta, EpisodeSummary, encode_jpeg, episode_path
from dime_cli.episodes.writer import EpisodeWriter
from dime_cli.learn.rollout import SimConfig, TaskSim
from dime_cli.learn.scripted import ScriptedPolicy


@dataclass
class ScriptedRecordConfig:
    """How scripted episodes are recorded."""

    rate_hz: float = 30.0
    """Rate of the operator's fingertip targets (the camera rate of teleoperation)."""
    robot_image_hz: float = 5.0
    """Rate of the rendered robot image (0: none)."""
    robot_image_size: int = 128
    """Side of the square robot image (pixels), as ``dime record`` renders it."""
    joint_state_hz: float = 300.0
    """Rate of the logged joint states (the control rate; lower it for small bundled sets)."""
    max_seconds: float | None = None
    """End an episode after this long (s); None: the task's time limit."""
    successes_only: bool = False
    """Discard unsuccessful episodes and go on (new seeds) until ``count`` successes (at most 3 x count tries)."""


Progress = Callable[[int, EpisodeSummary], None]
"""Called after each episode with (index, summary)."""


def record_scripted(task: str, count: int, out: Path, seed: int = 0, options: dict[str, Any] | None = None,
                    config: ScriptedRecordConfig | None = None,
                    progress: Progress | None = None) -> list[EpisodeSummary]:
    """Record ``count`` scripted episodes of ``task`` (seeds seed, seed+1, ...) into ``out``; returns summaries."""
    config = config or ScriptedRecordConfig()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sim = TaskSim(task, options, SimConfig(action_hz=config.rate_hz))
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
    finally:
        sim.close()
    return summaries


def _record_one(sim: TaskSim, seed: int, out: Path, config: ScriptedRecordConfig) -> EpisodeSummary | None:
    obs = sim.reset(seed)
    origin = sim.backend.read().stamp
    meta = EpisodeMeta(task=sim.task_name, task_options=sim.options, seed=seed, operator="scripted",
                       calibration="", backend="mujoco", hand=sim.desc.name, joint_names=sim.desc.joint_names,
                       camera_hz=config.rate_hz, source=f"scripted:{sim.task_name}", retargeter="scripted",
                       clock_origin=origin)
    writer = EpisodeWriter(episode_path(out, sim.task_name), meta)
    policy = ScriptedPolicy(sim.task_name, config.rate_hz)
    every = max(1, round(300.0 / config.joint_state_hz))
    count = [0]

    def on_state(state: Any) -> None:
        if count[0] % every == 0:
            writer.log_joint_state(state.stamp - origin, state)
        count[0] += 1

    sim.state_hooks.append(on_state)
    next_image = 0.0
    limit = config.max_seconds
    try:
        while True:
            t = sim.backend.read().stamp - origin
            _log_frame(writer, sim, t)
            if config.robot_image_hz > 0 and t >= next_image - 1e-9:
                next_image = t + 1.0 / config.robot_image_hz
                rgb = sim.render(config.robot_image_size)
                writer.log_robot_image(t, encode_jpeg(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)))
            targets = policy.act(obs)
            writer.log_targets(t, targets)
            status = sim.step(targets)
            obs = sim.observe()
            if status.done or (limit is not None and status.time >= limit):
                _log_frame(writer, sim, sim.backend.read().stamp - origin)
                break
    except BaseException:
        writer.discard()
        raise
    finally:
        sim.state_hooks.remove(on_state)
    kind = "success" if status.success else "dropped" if status.dropped else "timeout"
    if config.successes_only and not status.success:
        writer.discard()
        return None
    return writer.close({"status": kind, "success": bool(status.success), "dropped": bool(status.dropped),
                         "duration_s": round(status.time, 3), "reward": status.rewards["total"],
                         "angle_deg": round(float(np.degrees(status.state.angle)), 2)})


def _log_frame(writer: EpisodeWriter, sim: TaskSim, t: float) -> None:
    status = sim.status
    assert status is not None
    writer.log_fingertips(t, sim.backend.fingertips())
    angle = status.state.angle if sim.task_name == "spin" else None
    writer.log_object(t, sim.task.object_position(sim.data), status.state.quat, angle)
    writer.log_status(t, {"reward": status.rewards["total"], "terms": status.rewards, "success": status.success,
                          "dropped": status.dropped, "time": status.time})
