"""``dime bench learn``: INN query latency against brute-force numpy, VINN encoder training and embedding speed,
rollout throughput of the runner with 1, 2 and N worker processes (ratios to one worker, the serial runner), and
the image policies' robot image in the flat look against the full one.

The synthetic states imitate demonstrations: many smooth random walks in 15-d (a demonstration is a trajectory),
standardized as INN standardizes them. The baseline is the plain numpy scan a first implementation would write
(``np.linalg.norm(X - q, axis=1)`` then ``argpartition``), timed in the same run on the same queries.
"""

from __future__ import annotations

import time

import numpy as np

from dime_cli.bench.report import BenchReport
from dime_cli.learn.knn_index import BruteForceIndex, KDTreeIndex, build_index

K = 5
"""Neighbours per query."""


def _trajectories(n: int, seed: int = 0, length: int = 500) -> np.ndarray:
    rng = np.random.default_rng(seed)
    starts = rng.normal(size=(n // length + 1, 15))
    walk = np.cumsum(rng.normal(scale=0.02, size=(n, 15)), axis=0)
    pts = walk + np.repeat(starts, length, axis=0)[:n] - np.repeat(walk[::length], length, axis=0)[:n]
    return (pts - pts.mean(0)) / pts.std(0)


def _per_query(fn, queries: np.ndarray) -> float:
    t = time.perf_counter()
    for q in queries:
        fn(q)
    return (time.perf_counter() - t) / len(queries) * 1e3


def _naive(points: np.ndarray, k: int):
    def query(q: np.ndarray) -> np.ndarray:
        d = np.linalg.norm(points - q, axis=1)
        return np.argpartition(d, k)[:k]

    return query


def run(quick: bool = False) -> BenchReport:
    """Measure INN query latency (10^4 and 10^6 synthetic frames) and BYOL training / embedding throughput."""
    report = BenchReport("learn", "Learning: INN neighbour search, VINN encoder")
    rng = np.random.default_rng(1)
    sizes = [(10_000, 0.1), (100_000 if quick else 1_000_000, 1.0)]
    for n, goal in sizes:
        pts = _trajectories(n)
        queries = pts[rng.integers(0, n, 100 if quick else 400)] + rng.normal(
            scale=0.05, size=(100 if quick else 400, 15)
        )
        t0 = time.perf_counter()
        index = build_index(pts, "auto")
        build_s = time.perf_counter() - t0
        ours = _per_query(lambda q, ix=index: ix.query(q, K), queries)
        base = _per_query(_naive(pts, K), queries[:50])  # the scan is slow: 50 queries time it well
        kind = "exact KD-tree" if isinstance(index, KDTreeIndex) else "exact brute force (norm expansion)"
        report.add(
            f"INN query, {n:.0e} frames, k={K} ({kind})",
            ours,
            "ms",
            "numpy norm + argpartition",
            ours / base,
            f"< {goal} ms",
            ours < goal,
        )
        report.notes.append(f"{n:.0e} frames: index built in {build_s:.2f} s; baseline {base:.3g} ms per query")
        if n == 10_000:
            tree = _per_query(lambda q, ix=KDTreeIndex(pts): ix.query(q, K), queries)
            brute = _per_query(lambda q, ix=BruteForceIndex(pts): ix.query(q, K), queries)
            report.notes.append(
                f"at 1e4 frames: KD-tree {tree:.3g} ms, brute force {brute:.3g} ms per query "
                "(the auto threshold picks between them)"
            )
    _rollouts(report, quick)
    _judged_on(report, quick)
    _byol(report, quick)
    _robot_images(report, quick)
    return report


def _robot_images(report: BenchReport, quick: bool) -> None:
    """The learners' 48 px robot image (``side`` camera) in the cheaper looks against the full one (the bundle's),
    interleaved on the same seeded states of each task."""
    from dime_cli.learn.rollout import TaskSim

    size, states, reps = 48, (2 if quick else 10), (2 if quick else 5)
    looks = ("full", "smooth", "flat")
    for task in ("flip", "spin", "rotate"):
        sim = TaskSim(task)
        try:
            times: dict[str, list[float]] = {look: [] for look in looks}
            for look in looks:  # warm-up: the GL contexts are made
                sim.render(size, quality=look)
            for seed in range(states):
                sim.reset(seed)
                for _ in range(reps):
                    for look in looks:
                        t0 = time.perf_counter()
                        sim.render(size, quality=look)
                        times[look].append(time.perf_counter() - t0)
        finally:
            sim.close()
        ms = {look: float(np.median(times[look])) * 1e3 for look in looks}
        for look, what in (("smooth", "multisampling only"), ("flat", "no shadow, reflection or multisampling")):
            report.add(
                f"{task} robot image, {size} px, {look} look ({what})",
                ms[look],
                "ms",
                f"the full look ({ms['full']:.3g} ms)",
                ms[look] / ms["full"],
            )


def _judged_on(report: BenchReport, quick: bool) -> None:
    """Table I's two rotate cells from one rollout per trial (Rotate 90 judged on Rotate 180's episodes) against
    their two evaluations, on the same seeds with the scripted operator (it turns the cube 90 degrees in some trials
    of the shortened limit and 180 in fewer, as a learner does)."""
    from dime_cli.learn.evaluate import evaluate
    from dime_cli.learn.scripted import ScriptedPolicy

    policy, trials, limit = ScriptedPolicy("rotate"), (1 if quick else 4), (6.0 if quick else 20.0)
    ninety, half = {"time_limit": limit, "target_angle_deg": 90.0}, {"time_limit": limit, "target_angle_deg": 180.0}
    t0 = time.perf_counter()
    own = evaluate(policy, "rotate", trials, 9000, ninety, 30.0)
    evaluate(policy, "rotate", trials, 9000, half, 30.0)
    two = time.perf_counter() - t0
    t0 = time.perf_counter()
    shared = evaluate(policy, "rotate", trials, 9000, half, 30.0, also=[ninety])
    one = time.perf_counter() - t0
    same = shared.also[0].trials == own.trials
    report.add(
        f"Rotate 90 + 180 cells, Rotate 90 judged on the 180 episodes ({trials} scripted trials of {limit:g} s)",
        one,
        "s",
        "the two cells evaluated one after the other",
        one / two,
        "identical Rotate 90 trials",
        same,
    )
    outcomes = ", ".join(f"{t.outcome} {t.time:.1f} s" for t in own.trials)
    report.notes.append(f"Rotate 90 trials, as judged on their own episodes and on the 180 ones: {outcomes}")


def _byol(report: BenchReport, quick: bool) -> None:
    try:
        from dime_cli.learn.byol import BYOLConfig, embed, train_byol
    except Exception as exc:  # the learn extra is missing
        report.notes.append(f"VINN figures skipped: {exc}")
        return
    rng = np.random.default_rng(0)
    n = 64 if quick else 512
    images = rng.integers(0, 255, size=(n, 96, 96, 3), dtype=np.uint8)
    config = BYOLConfig(epochs=1 if quick else 2)
    t0 = time.perf_counter()
    encoder, _ = train_byol(images, config)
    per_epoch = (time.perf_counter() - t0) / config.epochs
    report.add(
        f"BYOL training epoch ({n} images of 96x96 -> {config.image_size}px, batch {config.batch_size})", per_epoch, "s"
    )
    t0 = time.perf_counter()
    embed(encoder, images, config.image_size)
    rate = n / (time.perf_counter() - t0)
    report.add("VINN embedding throughput (batched)", rate, "images/s")
    t0 = time.perf_counter()
    for im in images[:32]:
        embed(encoder, im[None], config.image_size)
    report.add("VINN embedding of one image (the policy's per-step cost)", (time.perf_counter() - t0) / 32 * 1e3, "ms")


def _rollouts(report: BenchReport, quick: bool) -> None:
    """Trials per second of short seeded episodes (flip, random targets) with 1, 2 and N workers; each pool is warmed
    up with one batch first, so the figures are the steady state a benchmark table sees."""
    import os

    from dime_cli.learn.baselines import RandomPolicy
    from dime_cli.learn.rollout import SimConfig
    from dime_cli.learn.runner import ProcessRunner, RolloutJob, Runner, SerialRunner

    policy = RandomPolicy("flip", np.full(12, -0.02), np.full(12, 0.12))
    n = 2 if quick else 12
    jobs = [RolloutJob("flip", 5000 + i, {"time_limit": 1.0}, SimConfig()) for i in range(n)]
    cores = os.cpu_count() or 1
    counts = [1, 2] if quick else sorted({1, 2, cores})
    rates: dict[int, float] = {}
    for w in counts:
        runner: Runner = SerialRunner() if w == 1 else ProcessRunner(w)
        with runner:
            runner.run(policy, jobs[: max(1, w)])  # warm-up: workers started, scenes built
            t0 = time.perf_counter()
            runner.run(policy, jobs)
            rates[w] = n / (time.perf_counter() - t0)
    for w in counts:
        report.add(
            f"rollouts, {w} worker{'s' if w > 1 else ''} ({n} flip episodes of 1.2 s)",
            rates[w],
            "trials/s",
            "1 worker (serial runner)",
            rates[w] / rates[1],
        )
    report.notes.append(f"rollout throughput measured on {cores} cores; other work on the machine lowers the ratios")
