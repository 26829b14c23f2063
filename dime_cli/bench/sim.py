"""``dime bench sim``: IK, the 300 Hz control step, tracking error, and the MuJoCo backend against raw physics."""

from __future__ import annotations

import time

import mujoco
import numpy as np

from dime_cli.bench.report import BenchReport
from dime_cli.control.controller import HandController
from dime_cli.loop.core import HandLoop, LoopConfig
from dime_cli.rates import CONTROL_HZ


def _collision_free_poses(controller: HandController, model: mujoco.MjModel, n: int, rng) -> list[np.ndarray]:
    """Joint poses around home with no contact, so targets are reachable and the way there is free."""
    data = mujoco.MjData(model)
    index, home = controller.ik.index, controller.desc.home
    poses: list[np.ndarray] = []
    while len(poses) < n:
        q = home + 0.5 * (rng.uniform(controller.lower, controller.upper) - home)
        data.qpos[:] = 0.0
        data.qpos[index.qpos] = q
        mujoco.mj_forward(model, data)
        if data.ncon == 0:
            poses.append(q)
    return poses


def _ik_figures(report: BenchReport, controller: HandController, poses: list[np.ndarray], quick: bool) -> None:
    ik = controller.ik
    # Teleoperation-like: targets move smoothly between poses and arrive at 30 Hz, warm-started.
    times, iters, errors = [], [], []
    q = controller.desc.home.copy()
    steps = 10 if quick else 30  # frames between two poses (1 s at 30 Hz)
    for a, b in zip(poses[:-1], poses[1:], strict=True):
        ta, tb = ik.fingertips(a), ik.fingertips(b)
        for s in range(1, steps + 1):
            target = ta + (tb - ta) * s / steps
            t0 = time.perf_counter()
            result = ik.solve(target, q)
            times.append(time.perf_counter() - t0)
            iters.append(result.iterations)
            errors.append(result.error)
            q = result.q
    t = np.asarray(times) * 1e3
    report.add(
        "IK solve, moving targets at 30 Hz (median)",
        float(np.median(t)),
        "ms",
        goal="well under 1 ms",
        met=bool(np.median(t) < 1.0),
    )
    report.add("IK solve, moving targets at 30 Hz (p99)", float(np.percentile(t, 99)), "ms")
    report.add(
        "IK iterations to 1 mm, moving targets (median / max)",
        float(np.median(iters)),
        "it",
        baseline=f"max {max(iters)}",
    )
    report.add("IK residual, moving targets (p99)", float(np.percentile(errors, 99)) * 1e3, "mm")
    # Large jumps: every solve starts at the previous, unrelated pose.
    times, iters = [], []
    for a, b in zip(poses[:-1], poses[1:], strict=True):
        target = ik.fingertips(b)
        t0 = time.perf_counter()
        result = ik.solve(target, a)
        times.append(time.perf_counter() - t0)
        iters.append(result.iterations)
    t = np.asarray(times) * 1e3
    report.add("IK solve, random jumps (median)", float(np.median(t)), "ms")
    report.add("IK solve, random jumps (p99)", float(np.percentile(t, 99)), "ms")
    report.add("IK iterations to 1 mm, random jumps (median)", float(np.median(iters)), "it")
    _unreachable_figures(report, controller, poses)


def _unreachable_figures(report: BenchReport, controller: HandController, poses: list[np.ndarray]) -> None:
    """Targets out of reach, as a poorly trained learner sends them: each fingertip of a reachable pose moved 3-8 cm
    in a random direction; each solved from the same start (the previous solution) with the stall rule and without
    it (``IKConfig.stall = 0``: up to 20 iterations, stopping only when the iterate stops moving), interleaved."""
    from dataclasses import replace

    from dime_cli.control.ik import FingertipIK

    ik = controller.ik
    plain = FingertipIK(controller.desc, replace(ik.config, stall=0.0))
    rng = np.random.default_rng(3)
    spent: dict[str, list[float]] = {"stall": [], "plain": []}
    iters: dict[str, list[int]] = {"stall": [], "plain": []}
    farther = []
    seed = controller.desc.home.copy()
    for q in poses:
        push = rng.normal(size=(len(ik.tasks), 3))
        push *= rng.uniform(0.03, 0.08, size=(len(ik.tasks), 1)) / np.linalg.norm(push, axis=1, keepdims=True)
        target = ik.fingertips(q) + push
        out = {}
        for name, solver in (("stall", ik), ("plain", plain)):
            t0 = time.perf_counter()
            out[name] = solver.solve(target, seed)
            spent[name].append(time.perf_counter() - t0)
            iters[name].append(out[name].iterations)
        farther.append(float((out["stall"].errors - out["plain"].errors).max()))
        seed = out["plain"].q
    stall, plain_ms = (float(np.median(spent[k])) * 1e3 for k in ("stall", "plain"))
    report.add(
        "IK solve, targets 3-8 cm out of reach (median)",
        stall,
        "ms",
        "the same solves without the stall rule",
        stall / plain_ms,
        "< 0.5x",
        stall / plain_ms < 0.5,
    )
    report.add(
        "IK out of reach: how much farther the stall rule leaves a fingertip (worst finger, p95)",
        float(np.percentile(farther, 95)) * 1e3,
        "mm",
        goal="< 1 mm (under the tracking error)",
        met=bool(np.percentile(farther, 95) < 1e-3),
    )
    report.notes.append(
        f"out-of-reach targets: {np.mean(iters['stall']):.1f} iterations per solve with the stall rule, "
        f"{np.mean(iters['plain']):.1f} without"
    )


def _loop_figures(report: BenchReport, loop: HandLoop, poses: list[np.ndarray], quick: bool) -> None:
    desc, controller, model, backend = loop.desc, loop.controller, loop.model, loop.scene
    backend.set_joint_positions(desc.home)
    settle = round((1.0 if quick else 1.5) * CONTROL_HZ)  # seconds of holding each target
    track = []
    loop_wall, loop_steps = 0.0, 0
    for q in poses:
        target = controller.ik.fingertips(q)
        loop.set_fingertip_targets(target)
        t0 = time.perf_counter()
        for _ in range(settle):
            loop.step()
        loop_wall += time.perf_counter() - t0
        loop_steps += settle
        track.append(np.linalg.norm(backend.fingertips() - target, axis=1).max())
    track_mm = np.asarray(track) * 1e3
    report.add(
        "fingertip tracking error after 1.5 s (median)",
        float(np.median(track_mm)),
        "mm",
        goal="< 2 mm",
        met=bool(np.median(track_mm) < 2.0),
    )
    report.add("fingertip tracking error after 1.5 s (max)", float(track_mm.max()), "mm")

    state = backend.read()
    n = 2000 if quick else 20000
    t0 = time.perf_counter()
    for _ in range(n):
        controller.torque(state, backend.period)
    step_us = (time.perf_counter() - t0) / n * 1e6
    report.add(
        "control step (PD + gravity comp. + safety, IK excluded)",
        step_us,
        "us",
        goal="well under 1 ms",
        met=bool(step_us < 1000),
    )

    # The same physics steps three ways, each from the same state with the same holding torques, interleaved in
    # rounds so that machine noise hits all alike.
    data = backend.data
    substeps = backend.substeps
    periods = round((1.0 if quick else 5.0) * CONTROL_HZ)
    controller.set_joint_targets(desc.home)
    tau = controller.gravity(desc.home)

    def restart() -> None:
        mujoco.mj_resetData(model, data)
        backend.set_joint_positions(desc.home)
        backend.apply(tau)

    raw, backend_only, full = [], [], []
    for _ in range(3 if quick else 7):
        restart()
        t0 = time.perf_counter()
        for _ in range(periods):
            mujoco.mj_step(model, data, nstep=substeps)
        raw.append(time.perf_counter() - t0)
        restart()
        t0 = time.perf_counter()
        for _ in range(periods):
            backend.read()
            backend.apply(tau)
            backend.wait()
        backend_only.append(time.perf_counter() - t0)
        restart()
        t0 = time.perf_counter()
        for _ in range(periods):
            loop.step()
        full.append(time.perf_counter() - t0)
    raw_s, be_s, full_s = min(raw), min(backend_only), min(full)
    overhead = be_s / raw_s - 1.0
    report.add(
        "MuJoCo backend overhead over raw mj_step (same physics steps)",
        overhead * 100,
        "%",
        baseline=f"raw mj_step {raw_s / periods * 1e6:.0f} us/period",
        ratio=be_s / raw_s,
        goal="<= 25%",
        met=bool(overhead <= 0.25),
    )
    report.add(
        f"full {CONTROL_HZ:g} Hz loop (controller + backend) per period",
        full_s / periods * 1e6,
        "us",
        baseline="raw mj_step",
        ratio=full_s / raw_s,
    )
    rtf = periods * backend.period / full_s
    report.add(f"{CONTROL_HZ:g} Hz loop speed against real time", rtf, "x", goal="> 1 (real time)", met=bool(rtf > 1))
    report.notes.append(
        f"hand {desc.name}; physics {substeps} x {model.opt.timestep * 1e3:.3f} ms per 3.33 ms control period; "
        f"{len(poses)} collision-free target poses; best of rounds for the loop timings."
    )


def run(quick: bool = False) -> BenchReport:
    """Measure the simulation figures of the foundation issue."""
    loop = HandLoop(LoopConfig(hand="allegro_right", settle_s=0.0))
    controller, model = loop.controller, loop.model
    rng = np.random.default_rng(0)
    poses = _collision_free_poses(controller, model, 6 if quick else 30, rng)
    report = BenchReport("sim", "Simulation: IK, control step, tracking, backend overhead")
    _ik_figures(report, controller, poses, quick)
    _loop_figures(report, loop, poses, quick)
    loop.close()
    return report
