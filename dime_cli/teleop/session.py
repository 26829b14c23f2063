"""The teleoperation loop: frames -> hand-keypoint model -> retargeting -> IK -> 300 Hz torque control -> hand.

Two ways to keep time:

- **real time** (webcam, the CAN hand, the viewer): the 300 Hz torque loop runs in a control process of its own
  (:class:`~dime_cli.loop.process.ControlProcess`: a Python thread would wait for perception's interpreter lock
  and miss its period) while this process does perception, retargeting and IK at camera rate, hands joint goals over
  through shared memory and mirrors the hand's state into its own scene for the viewer, the video and the task;
- **lockstep** (video and landmark files, replay, tests): after each camera frame the backend is stepped through
  exactly the control periods that fit in one frame interval, so a run is deterministic and as fast as the CPU allows.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dime_cli.control.backend import BACKENDS, BackendConfig, HandBackend, JointState
from dime_cli.control.controller import ControllerConfig, HandController
from dime_cli.hand import load_hand
from dime_cli.hand.description import HandDescription
from dime_cli.loop.core import HandLoop, LoopConfig, StateHook
from dime_cli.perception.prefetch import KeypointPrefetcher, Perceived
from dime_cli.perception.types import Frame, HandLandmarks
from dime_cli.rates import TARGET_HZ, steps_per
from dime_cli.teleop.stats import StageTimer
from dime_cli.teleop.status import LoopStatus

if TYPE_CHECKING:
    import mujoco

    from dime_cli.control.mujoco_backend import MujocoBackend
    from dime_cli.perception.hand_tracker import MediaPipeHandTracker
    from dime_cli.tasks.base import Task


PERCEPTION_NICE = 10
"""In real time the perception thread runs this much nicer than the control process (Linux weighs nice 10 about
a tenth of nice 0), so the 300 Hz loop keeps its period while the keypoint model computes."""


@dataclass
class TeleopConfig:
    """Options of a teleoperation run (``dime teleop`` and ``dime record`` share them)."""

    source: str = "demo"
    """Frame source: a webcam index ("0"), a video file, an image folder, a landmark file (.npy/.jsonl), or "demo"."""
    task: str | None = "rotate"
    """Task scene (flip, spin, rotate), or None for the hand alone."""
    task_options: dict[str, Any] = field(default_factory=dict)
    """The task's config options over its defaults (``make_task(task, **task_options)``; ``--option``)."""
    hand: str = "allegro_right"
    """Bundled hand name or a hand TOML file."""
    backend: str = "mujoco"
    """Hand backend: mujoco (simulated) or can (the real Allegro hand, or its emulator with can_interface=virtual)."""
    can_interface: str = "pcan"
    """python-can interface for the CAN backend: pcan, socketcan or virtual (the emulator)."""
    can_channel: str | None = None
    """CAN channel, e.g. PCAN_USBBUS1 or can0; None: the interface's default."""
    rt_priority: int = 0
    """SCHED_FIFO priority (1-99) of the real-time control loop; 0: normal priority (needs root or rtprio)."""
    dry_run: bool = False
    """CAN backend: print the frames it would send instead of sending them."""
    can_fault: str | None = None
    """CAN backend on the virtual interface: a fault the emulated hand injects (silence, drop, stuck, malformed,
    bus-off), or None."""
    can_fault_after: float = 1.0
    """Seconds after the servo is switched on that ``can_fault`` starts."""
    retargeter: str = "planar"
    """Retargeting: planar (the paper's calibrated linear map, fixed height) or spatial (3-D, from world landmarks)."""
    profile: str | None = None
    """Calibration profile file; None uses the bundled default profile."""
    hand_model: str | None = None
    """MediaPipe hand model bundle (.task) or folder; None: $DIME_HAND_MODEL, then the user cache."""
    keypoint_runtime: str = "auto"
    """Engine of the hand-keypoint model: opencv (OpenCV DNN), litert (the litert extra), or auto (litert when
    installed)."""
    realtime: bool | None = None
    """Pace the control loop to wall-clock time; None: yes for webcams, the CAN hand and the viewer, no (lockstep)
    for headless runs on files."""
    headless: bool = False
    """No windows; with ``out`` the side-by-side view is written to a video instead."""
    out: Path | None = None
    """Side-by-side video (camera with landmarks | rendered hand), mp4."""
    view_size: tuple[int, int] = (480, 360)
    """Size (width, height) of each half of the side-by-side view."""
    foxglove_port: int | None = None
    """Serve the run live to Foxglove on this WebSocket port (0: any free port); None: no live view."""
    foxglove_host: str = "127.0.0.1"
    """Address the Foxglove server binds to."""
    seed: int = 0
    """Seed of the task's reset."""
    duration: float | None = None
    """Stop after this many seconds of source time; None runs to the end of the source (or Ctrl-C)."""
    stop_when_done: bool = False
    """End the run when the task succeeds, drops its object or times out."""
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    """Settings of the torque controller and IK."""

    def is_live(self) -> bool:
        return self.source.isdigit()


@dataclass
class FrameResult:
    """What one camera frame produced, for hooks (the recorder) and tests."""

    frame: Frame
    """The source's frame."""
    landmarks: HandLandmarks | None
    """The hand the keypoint model saw (or the landmark file held); None: no hand."""
    targets: np.ndarray
    """Fingertip targets (4 x 3, wrist frame) made from this frame."""
    target_stamp: float
    """Backend time at which the targets took effect (the control step right after the IK)."""
    state: JointState
    """The latest joint state after this frame's control periods."""
    stamp: float
    """Backend time at which ``fingertips`` and ``task_status`` were measured."""
    fingertips: np.ndarray
    """Measured fingertips (4 x 3, wrist frame)."""
    task_status: object | None
    """The task's status (None without a task, or on the real hand)."""
    status: LoopStatus
    """The loop's status panel data."""


FrameHook = Callable[["TeleopSession", FrameResult], bool | None]
"""Called after every frame; returning True ends the run."""


class TeleopSession:
    """Builds the pipeline from a :class:`TeleopConfig` and runs it; every part is an attribute for tests and hooks."""

    def __init__(self, config: TeleopConfig) -> None:
        from dime_cli.perception.runtime import resolve_runtime
        from dime_cli.perception.sources import open_source
        from dime_cli.retarget import build_pipeline

        self.config = config
        self.keypoint_runtime = resolve_runtime(config.keypoint_runtime)  # a bad name fails before any work
        self.desc: HandDescription = load_hand(config.hand)
        # Real time for a webcam and a hand that paces itself (the real one); else lockstep, window or not:
        # --headless only closes windows, it never changes the run (docs/commands.md, "Vocabulary").
        auto = config.is_live() or BACKENDS.get(config.backend).paces_itself
        self.realtime = config.realtime if config.realtime is not None else auto
        self.pipeline = build_pipeline(config.retargeter, config.profile, self.desc)
        self.source = open_source(config.source)
        self.keypoints: MediaPipeHandTracker | None = None  # made on the first image: landmark files need no model
        loop_config = LoopConfig(
            hand=config.hand,
            task=config.task,
            task_options=dict(config.task_options),
            backend=BackendConfig(
                name=config.backend,
                interface=config.can_interface,
                channel=config.can_channel,
                dry_run=config.dry_run,
                rt_priority=config.rt_priority,
                fault=config.can_fault,
                fault_after=config.can_fault_after,
            ),
            controller=config.controller,
            control_process=self.realtime,
        )
        try:
            self.loop = HandLoop(loop_config, desc=self.desc)
        except BaseException:
            self.source.close()
            raise
        self.timer = StageTimer()
        self.status = LoopStatus(task=config.task or "", backend=config.backend)
        self.frame_hooks: list[FrameHook] = []
        self.targets = np.zeros((len(self.desc.fingers), 3))
        self.last_task_status = None
        self._frames: Iterator[Frame] | None = None
        self._prefetch: KeypointPrefetcher | None = None
        self.source_ended = False
        try:
            self.reset()
        except BaseException:
            self.close()
            raise

    # ---- the loop's parts, for hooks, the viewer and the recorder ----
    @property
    def backend(self) -> HandBackend:
        """The hand backend (a control process in real time)."""
        return self.loop.backend

    @property
    def sim(self) -> MujocoBackend:
        """The scene's simulated hand: the hand itself in lockstep on MuJoCo, else the mirror of the hand."""
        return self.loop.scene

    @property
    def model(self) -> mujoco.MjModel:
        return self.loop.model

    @property
    def task(self) -> Task | None:
        return self.loop.task

    @property
    def controller(self) -> HandController:
        return self.loop.controller

    @property
    def lock(self) -> threading.Lock:
        """Held while the scene changes (the viewer draws it from another thread)."""
        return self.loop.lock

    @property
    def state_hooks(self) -> list[StateHook]:
        """Called after every control step with the joint state (at 300 Hz)."""
        return self.loop.state_hooks

    def reset(self) -> None:
        """Reset the scene (seeded) and the controller; the hand holds the task posture while the object settles.

        ``reset_stamp`` becomes the backend time at the end of the settling: time 0 of an episode recorded from it.
        """
        self.loop.reset(self.config.seed)
        self.reset_stamp = self.loop.origin
        self.targets = self.controller.ik.fingertips(self.loop.posture)
        self.pipeline.reset()
        self.frame_index = 0

    def _keypoint_model(self):
        if self.keypoints is None:
            from dime_cli.perception.hand_tracker import HandTrackerConfig, MediaPipeHandTracker

            # Real time: one inference thread, leaving a core to the 300 Hz control process. Lockstep: two; the
            # model runs ahead on a thread of its own (KeypointPrefetcher) and, with both cores, no longer bounds
            # the frame rate (one thread: ~78 fps on the 2-core CI machine, two: ~107 fps; docs/benchmarks.md).
            threads = 1 if self.realtime else 2
            config = HandTrackerConfig(runtime=self.keypoint_runtime, threads=threads)
            self.keypoints = MediaPipeHandTracker(self.config.hand_model, config)
        return self.keypoints

    # ---- one frame ----
    def process_frame(self, frame: Frame, perceived: Perceived | None = None) -> FrameResult:
        """Perception (unless ``perceived`` brings it, computed ahead), retargeting and IK for one frame, then
        (lockstep) the control periods of one frame interval."""
        timer = self.timer
        landmarks = frame.landmarks
        if frame.image is not None and self.frame_index == 0:
            h, w = frame.image.shape[:2]
            self.pipeline.set_aspect(w / h)  # normalized x and y have different pixel scales
        if perceived is not None:
            landmarks = perceived.landmarks
            if perceived.model_ms > 0:
                timer.add("model", perceived.model_ms / 1e3)
        elif frame.image is not None and landmarks is None:
            with timer.time("model"):
                landmarks = self._keypoint_model().process(frame.image)
        with timer.time("retarget"):
            out = self.pipeline(landmarks, stamp=frame.stamp)
        self.targets = out.targets
        target_stamp = self.backend.read().stamp
        with timer.time("ik"):
            self.loop.set_fingertip_targets(self.targets)  # a control process takes the goal, a watchdog is fed
        # Lockstep: this frame's control periods run here ("control"); real time: the control process ran them, and
        # advance() only catches up with its states (not a control stage of this thread).
        stage = nullcontext() if self.loop.backend.runs_controller else timer.time("control")
        with stage:
            state = self.loop.advance(self._frame_interval())
        stamp = self.loop.stamp()
        task_status = self.last_task_status = self.loop.task_status()
        fingertips = self.loop.fingertips()
        self._update_status(frame, landmarks, out, task_status)
        self.frame_index += 1
        timer.tick_frame()
        return FrameResult(
            frame, landmarks, self.targets.copy(), target_stamp, state, stamp, fingertips, task_status, self.status
        )

    def _frame_interval(self) -> float:
        return 1.0 / (self.source.fps or TARGET_HZ)

    def _update_status(self, frame: Frame, landmarks: HandLandmarks | None, out, task_status) -> None:
        s = self.status
        s.frame = self.frame_index + 1
        s.sim_time = float(self.backend.read().stamp) - self.reset_stamp  # run time: the CAN clock is the bus's
        s.presence = landmarks.presence if landmarks is not None else 0.0
        s.tracking = out.status
        s.held_frames = self.pipeline.held_frames
        if self.keypoints is not None and landmarks is not None and out.status == "tracking":
            s.tracking = "tracking" if self.keypoints.tracking else "detecting"
        if task_status is not None:
            s.success, s.dropped = task_status.success, task_status.dropped
            s.reward = task_status.rewards["total"]
            s.progress = f"angle {np.degrees(task_status.state.angle):6.1f} deg"
        s.extra.update(self.backend.panel())
        periods = self.control_periods()
        if not self.realtime:  # lockstep: every period is exactly one backend period of simulated time
            s.control_hz, s.control_p99_ms = 1.0 / self.backend.period, self.backend.period * 1e3
        elif periods.size > 10:
            recent = periods[-steps_per(1.0) :]
            s.control_hz = 1.0 / float(np.mean(recent))
            s.control_p99_ms = float(np.percentile(recent, 99)) * 1e3

    def control_periods(self) -> np.ndarray:
        """Measured wall-clock control periods (s) in real time; empty in lockstep (every period is exact)."""
        return self.backend.measured_periods()

    # ---- the loop ----
    def run(self, on_frame: FrameHook | None = None, should_stop: Callable[[], bool] | None = None) -> LoopStatus:
        """Run until the source ends, ``duration`` passes, a hook returns True, or the task is done (if asked).

        The source is not rewound: a second call continues where the first stopped (one episode after another).
        """
        hooks = [*self.frame_hooks, *([on_frame] if on_frame else [])]
        if self._prefetch is None:
            self._frames = iter(self.source)
            # Decoding + keypoints of the next frame overlap this frame's retargeting, IK and (lockstep) control; in
            # real time the perception thread yields to the control process (lower priority) and does not read
            # ahead of a live camera.
            self._prefetch = KeypointPrefetcher(
                self._frames,
                self._keypoint_model,
                depth=1 if self.config.is_live() else 2,
                nice=PERCEPTION_NICE if self.realtime else 0,
            )
        frames = self._prefetch
        self.source_ended = False
        pace = self.realtime and not self.config.is_live()  # play files at their own rate in real time
        t_start = time.perf_counter()
        first_stamp: float | None = None
        while True:
            try:
                item: Perceived = next(frames)
            except StopIteration:
                self.source_ended = True
                break
            perceived, frame = item, item.frame
            self.timer.add("capture", perceived.capture_ms / 1e3)
            if pace:
                first_stamp = frame.stamp if first_stamp is None else first_stamp
                delay = t_start + (frame.stamp - first_stamp) - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
            if self.config.duration is not None and frame.stamp > self.config.duration:
                self.source_ended = True
                break
            result = self.process_frame(frame, perceived)
            stop = False
            for hook in hooks:
                stop = bool(hook(self, result)) or stop
            done = result.task_status is not None and result.task_status.done
            if stop or (self.config.stop_when_done and done) or (should_stop and should_stop()):
                break
        return self.status

    def close(self) -> None:
        """Torques off (always; the control process's child turns them off), release the source. Idempotent."""
        try:
            if self._prefetch is not None:
                self._prefetch.close()
            self.loop.close()
        finally:
            self.source.close()

    def __enter__(self) -> TeleopSession:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
