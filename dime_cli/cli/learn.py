"""``dime train``, ``dime eval`` and ``dime table``: learning from episodes (the ``learn`` extra)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from dime_cli import interrupts
from dime_cli.cli import app
from dime_cli.cli import options as o
from dime_cli.cli.argv import parse_options
from dime_cli.console import plural, print_json, progress
from dime_cli.console import stdout as console
from dime_cli.errors import DimeError

if TYPE_CHECKING:
    from dime_cli.learn.evaluate import EvalResult
    from dime_cli.learn.runner import TrialResult


def _progress() -> Progress:
    return progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[info]}"),
        TimeElapsedColumn(),
        transient=False,
    )


def _split(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


WORKERS = typer.Option(
    None, "--workers", "-j", min=1, help="Worker processes for the episodes (default: one per core; 1: this process)."
)
RAY_ADDRESS = typer.Option(
    None,
    "--ray-address",
    help="Run the episodes as Ray tasks on this cluster (host:port, or 'local' to start a local Ray instance; "
    "the ray extra). Results are identical to the worker processes' for the same seeds.",
)
PRIVILEGED = typer.Option(
    False,
    "--privileged",
    help="Observe the object's exact position (an ablation); by default policies see it through the tracker model "
    "(noise, dropouts, latency: dime sim --task T --info).",
)


@app.command()
def train(
    method: str = typer.Argument(
        ...,
        help="Learner: inn, vinn, bc (MLP on the state), vbc (CNN on images); or RL in simulation: ppo, bcrl "
        "(PPO from BC), dapg, npg (DAPG without demonstrations).",
    ),
    data: Path | None = o.DATA,
    out: Path = typer.Option(..., "--out", "-o", help="Policy file to write (.npz); RL: the run folder."),
    task: str | None = o.task_option(
        None,
        help="Refuse episodes of any other task; without --data, which bundled set to train on (default rotate); "
        "RL: the task to learn",
    ),
    demos: int | None = typer.Option(None, "--demos", min=1, help="Use only the first N demonstrations."),
    preset: str = typer.Option("paper", "--preset", help="bc/vbc: paper, norm, norm+noise or norm+noise+chunk."),
    epochs: int | None = typer.Option(None, "--epochs", min=1, help="bc/vbc/vinn: training epochs."),
    option: list[str] = typer.Option(
        [],
        "--option",
        help="Any config field of the learner, KEY=VALUE (repeatable); VINN's BYOL fields as byol_KEY=VALUE; "
        "RL: DAPGConfig or PPOConfig fields.",
    ),
    steps: int | None = typer.Option(
        None, "--steps", min=1, help="RL: environment steps per seed (default 20000; --resume: the run's)."
    ),
    seeds: str | None = typer.Option(
        None, "--seeds", help="RL: run seeds, e.g. 0-9 or 0,2,5, one run each (default 0; --resume: the run's)."
    ),
    resume: bool = typer.Option(
        False,
        "--resume",
        help="RL: continue the run in --out from its checkpoints; options not given take the run's settings.",
    ),
    workers: int | None = WORKERS,
    ray_address: str | None = RAY_ADDRESS,
    action_hz: float | None = typer.Option(
        None, "--action-hz", help="RL: rate of the joint-target actions (Hz; default 10)."
    ),
    horizon: float | None = typer.Option(
        None, "--horizon", help="RL: episode length (s); default flip 2.5, spin 10, rotate 30."
    ),
    turn: bool | None = typer.Option(
        None,
        "--turn/--no-turn",
        help="RL: also observe the object's turn since the episode's start (39-d; docs/rl.md measures it; "
        "default off).",
    ),
    action: str | None = typer.Option(
        None,
        "--action",
        help="RL: goal (an action is the normalized joint goal) or change (it changes the goal, which is then "
        "observed too; docs/rl.md measures both on Spin); default goal.",
    ),
    eval_every: int | None = typer.Option(
        None, "--eval-every", min=1, help="RL: evaluate every N iterations (default 1)."
    ),
    eval_episodes: int | None = typer.Option(
        None, "--eval-episodes", min=1, help="RL: held-out evaluation episodes (default 10)."
    ),
) -> None:
    """Train a policy on recorded episodes and save it to one file; or train RL in simulation into a run folder."""
    from dime_cli.rl.methods import METHODS as RL_METHODS

    if method in RL_METHODS:
        import os

        from dime_cli.cli.rl import train_rl

        train_rl(
            method,
            task,
            data,
            demos,
            out,
            steps,
            seeds,
            resume,
            workers if workers is not None else (os.cpu_count() or 1),
            ray_address,
            action_hz,
            horizon,
            turn,
            action,
            eval_every,
            eval_episodes,
            parse_options(option, "k=3"),
        )
        return
    from dime_cli.learn.dataset import load_demonstrations
    from dime_cli.learn.train import LEARNERS, planned_epochs, train_policy

    if method not in LEARNERS:
        raise LEARNERS.unknown(method, RL_METHODS)
    from dime_cli.tasks import resolve_task

    base = None if task is None else resolve_task(task)[0]
    demo = load_demonstrations(o.demonstrations(data, task or "rotate"), base, images=method in ("vinn", "vbc"))
    if demos is not None:
        demo = demo.first(demos)
    opts = parse_options(option, "k=3")
    if method in ("bc", "vbc"):
        opts["preset"] = preset
    if epochs is not None:
        opts["byol_epochs" if method == "vinn" else "epochs"] = epochs
    total = planned_epochs(method, opts)
    with _progress() as bar:
        job = bar.add_task(
            f"train {method} on {plural(demo.n_episodes, 'demo')} ({plural(len(demo.states), 'transition')})",
            total=total,
            info="",
        )
        policy = train_policy(
            method, demo, opts, progress=lambda e, loss: bar.update(job, completed=e + 1, info=f"loss {loss:.4g}")
        )
        bar.update(job, completed=total)
    policy.save(out)
    console.print(f"wrote the {method} policy for task '{demo.task}' to {out}")


def _note_kept(result: EvalResult, trials: int, video: Path | None) -> None:
    """After Ctrl-C: the trials (and video) an interrupted evaluation kept, for the last line."""
    if result.interrupted:
        interrupts.note(f"{len(result.trials)} of {trials} trials" + (f", the video {video}" if video else ""))


@app.command("eval")
def eval_(
    policy: str = typer.Option(
        ...,
        "--policy",
        help="Policy file from 'dime train' (RL policies run in the environment they were trained in), a baseline "
        "(hold, random, replay), or 'scripted' for the task's scripted operator.",
    ),
    task: str | None = o.task_option(None, help="Task to run (default rotate; an RL policy: its own)"),
    trials: int = typer.Option(50, "--trials", min=1, help="Seeded episodes (seeds seed, seed+1, ...)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the first trial."),
    episode: int = typer.Option(0, "--episode", min=0, help="replay: which demonstration's actions to replay."),
    data: Path | None = typer.Option(
        None,
        "--data",
        help="random/replay: the demonstrations that give the action box or the sequence (default: the bundled "
        "scripted demonstrations of --task).",
    ),
    action_hz: float | None = typer.Option(
        None,
        "--action-hz",
        help="Rate at which the policy acts (default 5 Hz as recorded; 30 Hz for the scripted operator).",
    ),
    stream_hz: float = typer.Option(
        30.0,
        "--stream-hz",
        help="Between two actions, stream targets linearly at this rate, as teleoperation does (0: hold each action).",
    ),
    option: list[str] = typer.Option(
        [],
        "--option",
        help="Task option KEY=VALUE, repeatable (e.g. --option time_limit=60); see dime sim --task T --info. "
        "Not for RL policies, which run in the environment they were trained in.",
    ),
    gait: list[str] = o.GAIT,
    privileged: bool = PRIVILEGED,
    sample: bool = typer.Option(
        False,
        "--sample",
        help="RL policy files: act with draws from the policy (seeded by each trial's reset seed), as its training "
        "rollouts do; default its mean action.",
    ),
    workers: int | None = WORKERS,
    ray_address: str | None = RAY_ADDRESS,
    video: Path | None = typer.Option(None, "--out", "-o", "--video", help="Write the first trial(s) to this mp4."),
    video_trials: int = typer.Option(1, "--video-trials", min=1, help="How many trials --video records."),
    view_size: str = typer.Option(
        "480x360", "--view-size", metavar="WxH", help="Size of the --video frames (30 fps, the camera rate)."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print the result as JSON instead of a table."),
) -> None:
    """Evaluate a policy in MuJoCo: success rate with a 95% Wilson interval and mean time to success."""
    from dime_cli.cli.argv import parse_size
    from dime_cli.evaluation import EvalRequest, evaluate_request
    from dime_cli.learn.runner import make_runner

    request = EvalRequest(
        policy=policy,
        task=task,
        trials=trials,
        seed=seed,
        episode=episode,
        data=data,
        action_hz=action_hz,
        stream_hz=stream_hz,
        task_options=parse_options(option, "time_limit=60"),
        privileged=privileged,
        gait=parse_options(gait, "centring=0.5", "--gait"),
        sample=sample,
        video=video,
        video_trials=video_trials,
        video_size=parse_size(view_size),
    )
    with make_runner(workers if trials > 1 else 1, ray_address) as runner:
        if as_json:
            result = evaluate_request(request, runner)
        else:
            with _progress() as bar:
                job = bar.add_task(f"eval {policy}", total=trials, info="")
                wins = [0]

                def tick(i: int, r: TrialResult) -> None:
                    wins[0] += r.outcome == "success"
                    bar.update(job, advance=1, info=f"{wins[0]} succeeded")

                result = evaluate_request(request, runner, tick)
        runner_name = runner.name
    _note_kept(result, trials, video)
    if as_json:
        print_json(result.to_dict())
        return
    lo, hi = result.interval
    stopped = f" (interrupted after {len(result.trials)} of {trials} trials)" if result.interrupted else ""
    seen = "exact object position" if privileged else "tracked object position"
    table = Table(title=f"{result.policy} policy on {result.task} ({seen}, {runner_name} runner){stopped}")
    for col in ("trials", "successes", "success rate", "95% Wilson", "mean time to success"):
        table.add_column(col)
    mt = result.mean_time_to_success
    table.add_row(
        str(len(result.trials)),
        str(result.successes),
        f"{100 * result.success_rate:.1f}%",
        f"{100 * lo:.1f}-{100 * hi:.1f}%",
        "-" if mt is None else f"{mt:.1f} s",
    )
    console.print(table)
    if video is not None:
        console.print(f"wrote {video}")


@app.command("table")
def table_(
    tasks: str = typer.Option(
        "flip,spin,rotate90,rotate180",
        "--tasks",
        help="Columns, comma-separated task names as --task spells them: flip, spin, rotate90, rotate180.",
    ),
    methods: str = typer.Option(
        "hold,random,replay,scripted,inn,bc,bc-fixed,vinn,vbc",
        "--methods",
        help="Rows, comma-separated: the baselines hold, random, replay (open loop: demonstration k as network k) "
        "and scripted (the closed-loop operator), and the learners inn, bc (the paper's model), bc-fixed "
        "(normalised, noise, chunks), vinn, vbc.",
    ),
    networks: int = typer.Option(
        3,
        "--networks",
        min=1,
        help="Trained networks (training seeds 0..N-1) per learned cell; INN is trained once; replay replays "
        "demonstrations 0..N-1.",
    ),
    demos: int = typer.Option(10, "--demos", min=1, help="Demonstrations per task (5, 10, 20, 30...)."),
    trials: int = typer.Option(50, "--trials", min=1, help="Evaluation episodes per network and cell."),
    seed: int = typer.Option(0, "--seed", help="Seed of the first evaluation episode."),
    data: Path | None = typer.Option(
        None,
        "--data",
        help="Folder with one subfolder of episodes per task (default: the bundled scripted demonstrations).",
    ),
    out: Path = typer.Option(
        Path("table"),
        "--out",
        "-o",
        help="Folder for table.md, table.csv, table.png and cells.jsonl (every finished cell, written as it ends).",
    ),
    resume: bool = typer.Option(
        False, "--resume", help="Continue the table in --out: its finished cells are kept, the others run."
    ),
    stream_hz: float = typer.Option(
        30.0,
        "--stream-hz",
        help="Between two 5 Hz actions, stream targets linearly at this rate (0: hold each action).",
    ),
    option: list[str] = typer.Option(
        [], "--option", help="METHOD.KEY=VALUE: a learner option for one row (repeatable), e.g. bc.epochs=20."
    ),
    privileged: bool = PRIVILEGED,
    workers: int | None = WORKERS,
    ray_address: str | None = RAY_ADDRESS,
) -> None:
    """The paper's Table I in simulation: baselines, the scripted operator and every learner on every task, as
    Markdown (with the paper's real-hand figures in a table of their own), CSV and a PNG chart."""
    from dime_cli.learn.benchmark import CellRun, planned_runs, run_benchmark
    from dime_cli.learn.runner import make_runner

    overrides: dict[str, dict[str, object]] = {}
    for key, value in parse_options(option, "bc.epochs=20").items():
        m, sep, k = key.partition(".")
        if not sep:
            raise DimeError(f"--option: expected METHOD.KEY=VALUE, got '{key}'")
        overrides.setdefault(m, {})[k] = value
    cols, rows = _split(tasks), _split(methods)
    total = len(planned_runs(rows, cols, networks))
    with make_runner(workers, ray_address) as runner, _progress() as bar:
        job = bar.add_task("table", total=total, info="")

        def tick(run: CellRun) -> None:
            bar.update(job, advance=1, info=f"{run.row} on {run.column}: {100 * run.result.success_rate:.0f}%")

        result = run_benchmark(
            rows, cols, demos, trials, seed, data, overrides, tick, stream_hz, networks, privileged, runner, out, resume
        )
    console.print(result.to_markdown(), markup=False, highlight=False)
    console.print("paper (real hand):", markup=False)
    console.print(result.paper_markdown(), markup=False, highlight=False)
    if not result.interrupted:
        for name in ("table.md", "table.csv", "table.png", "cells.jsonl"):
            console.print(f"wrote {out / name}")


app.command("benchmark", hidden=True, help="Old name of `dime table` (the paper's Table I).")(table_)
