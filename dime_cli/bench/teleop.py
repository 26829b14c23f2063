"""``dime bench teleop``: per-stage latency, end-to-end fps and control jitter of the teleop loop.

The input is a 640x480 video of a hand named by ``$DIME_BENCH_VIDEO``, else the bundled demo landmarks drawn as a
hand (it ships: the bench needs no external data). The hand model is resolved as ``dime teleop`` does
(``--hand-model`` / ``$DIME_HAND_MODEL`` / the bundled models). Both keypoint runtimes are measured where LiteRT is
installed; the goals apply to the default (auto) one.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

from dime_cli.bench.report import BenchReport
from dime_cli.rates import CONTROL_HZ, CONTROL_PERIOD
from dime_cli.teleop.session import TeleopConfig, TeleopSession

PEER_MS = (5.5, 6.5)
"""dex-retargeting 0.5.0's vector retargeter for the Allegro hand, median per frame on this CPU (the issue's figure;
not measured here: it needs pinocchio and the hand URDFs)."""


def _hand_model() -> str:
    from dime_cli.perception.assets import resolve_hand_model

    return str(resolve_hand_model(None))


def _lockstep(video: Path, model: str, runtime: str, out: Path | None = None) -> tuple[float, dict, int, int]:
    """(wall seconds, stage summary, frames, detector runs) of one lockstep run; ``out``: with the side-by-side
    video (the same hook as ``dime teleop --out``)."""
    from dime_cli.teleop.app import SideBySide

    config = TeleopConfig(
        source=str(video), task="rotate", headless=True, hand_model=model, realtime=False, keypoint_runtime=runtime
    )
    with TeleopSession(config) as session:
        session._keypoint_model()  # load the model before timing
        video_hook = SideBySide(session, out, config.view_size) if out is not None else None
        t0 = time.perf_counter()
        session.run(video_hook)
        wall = time.perf_counter() - t0
        if video_hook is not None:
            video_hook.close(True)
        assert session.keypoints is not None
        return wall, session.timer.summary(), session.status.frame, session.keypoints.stats.detector_runs


def _lockstep_rows(report: BenchReport, video: Path, model: str, runtimes: list[str], tmp: Path) -> None:
    walls: dict[str, list[float]] = {r: [] for r in runtimes}
    video_walls: list[float] = []
    auto = runtimes[-1]
    summary: dict = {}
    frames = detector_runs = 0
    for _ in range(2):  # alternate, so that load from other work falls on every variant alike
        for r in runtimes:
            wall, stages, frames, runs = _lockstep(video, model, r)
            walls[r].append(wall)
            if r == auto:
                summary, detector_runs = stages, runs
        video_walls.append(_lockstep(video, model, auto, tmp / "side_by_side.mp4")[0])
    for stage in ("capture", "model", "retarget", "ik", "control"):
        med, p99, _ = summary[stage]
        report.add(f"{stage} (median / p99), {auto}", med, "ms", baseline=f"p99 {p99:.3f} ms")
    per_frame = [summary["retarget"][0] + summary["ik"][0], summary["retarget"][1] + summary["ik"][1]]
    report.add(
        "retargeting + IK per frame (median)",
        per_frame[0],
        "ms",
        baseline="dex-retargeting 5.5-6.5 ms",
        ratio=per_frame[0] / np.mean(PEER_MS),
        goal="< 1 ms",
        met=bool(per_frame[0] < 1.0),
    )
    report.add("retargeting + IK per frame (p99)", per_frame[1], "ms", baseline="dex-retargeting 10-18 ms")
    for r in runtimes:
        fps = frames / min(walls[r])
        goal = r == auto
        report.add(
            f"end-to-end fps, lockstep, {r} (best of 2)",
            fps,
            "fps",
            baseline="camera 30 fps",
            ratio=fps / 30.0,
            goal=">= 90 fps" if goal else "",
            met=bool(fps >= 90.0) if goal else None,
        )
    extra_ms = (min(video_walls) - min(walls[auto])) / frames * 1e3
    report.add(
        f"headless side-by-side video, cost per frame over the same run without video ({auto}, best of 2)",
        extra_ms,
        "ms",
        baseline=f"no video {min(walls[auto]) / frames * 1e3:.2f} ms per frame",
        ratio=min(video_walls) / min(walls[auto]),
        goal="<= 16.7 ms (1/60 s)",
        met=bool(extra_ms <= 1000 / 60),
    )
    report.add("palm detector runs (tracking)", detector_runs, f"of {frames} frames")


def _jitter(
    report: BenchReport, video: Path, model: str, seconds: float, rt_priority: int = 0, runtime: str = "auto"
) -> None:
    period = CONTROL_PERIOD
    label = (f"SCHED_FIFO {rt_priority}" if rt_priority else "normal priority") + f", {runtime}"
    # Baseline in the same run: the control process with no perception (a landmark file source).
    idle = TeleopConfig(
        source="demo", task="rotate", headless=True, realtime=True, duration=seconds, rt_priority=rt_priority
    )
    with TeleopSession(idle) as session:
        session.run()
        base = session.control_periods()
    live = TeleopConfig(
        source=str(video),
        task="rotate",
        headless=True,
        hand_model=model,
        realtime=True,
        rt_priority=rt_priority,
        keypoint_runtime=runtime,
    )
    with TeleopSession(live) as session:
        session._keypoint_model()
        session.run()
        busy = session.control_periods()
        fps = session.timer.fps()
    p99_base, p99_busy = (float(np.percentile(p, 99)) * 1e3 for p in (base, busy))
    report.add(
        f"control period p99 while perception runs, {label}",
        p99_busy,
        "ms",
        baseline=f"no perception {p99_base:.3f} ms",
        ratio=p99_busy / p99_base,
        goal="within 10% of 3.33 ms",
        met=bool(abs(p99_busy - period * 1e3) <= 0.1 * period * 1e3),
    )
    report.add(f"control period median while perception runs, {label}", float(np.median(busy)) * 1e3, "ms")
    report.add(
        f"control rate while perception runs, {label}", 1.0 / float(np.mean(busy)), "Hz", goal=f"{CONTROL_HZ:g} Hz"
    )
    report.add(
        f"end-to-end fps, real time (video paced at 30 fps), {label}", fps, "fps", goal=">= 30 fps", met=bool(fps >= 29)
    )


def run(quick: bool = False) -> BenchReport:
    """Measure the teleop figures on a 640x480 video (``$DIME_BENCH_VIDEO`` or the drawn demo hand)."""
    from dime_cli.bench.landmarks import bench_video
    from dime_cli.perception.runtime import litert_available

    report = BenchReport("teleop", "Teleoperation: stage latency, fps, video cost, control jitter")
    load_before = os.getloadavg()[0]
    frames = 30 if quick else 150
    runtimes = ["opencv", *(["litert"] if litert_available() else [])]
    with tempfile.TemporaryDirectory() as tmp:
        video = bench_video(Path(tmp), frames)
        model = _hand_model()
        _lockstep_rows(report, video, model, runtimes, Path(tmp))
        for r in runtimes:
            _jitter(report, video, model, frames / 30.0, runtime=r)
        # root or an rtprio limit; else as normal priority
        _jitter(report, video, model, frames / 30.0, rt_priority=20, runtime=runtimes[-1])
    src = os.environ.get("DIME_BENCH_VIDEO") or "the drawn demo hand (bundled landmarks)"
    report.notes.append(
        f"{frames} frames of 640x480 video ({src}); inference threads: 2 in lockstep (perception runs a frame ahead "
        "on its own thread), 1 in real time; the dex-retargeting figures are the issue's, measured on this CPU, "
        "not in this run."
    )
    report.notes.append(
        "In real time the 300 Hz loop runs in a control process of its own (dime_cli/loop/"
        "process.py); its baseline is the same loop with a landmark-file source (no hand model). "
        "SCHED_FIFO needs root, CAP_SYS_NICE or an rtprio limit; without it that row repeats normal "
        "priority."
    )
    report.notes.append(
        f"1-minute load average {load_before:.1f} at the start, {os.getloadavg()[0]:.1f} at the end, on "
        f"{os.cpu_count()} cores: other jobs share this machine, so compare the ratios of one run."
    )
    return report
