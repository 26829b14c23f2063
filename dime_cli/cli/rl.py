"""The RL half of ``dime train`` (ppo, bcrl, dapg, npg) and ``dime plot curves``: option parsing and live progress
only; the work is :func:`dime_cli.rl.run.train_run` and :func:`dime_cli.rl.curves.plot_curves`."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn
from rich.table import Table

from dime_cli.cli import app
from dime_cli.console import progress
from dime_cli.console import stdout as console
from dime_cli.errors import DimeError

plot_app = typer.Typer(help="Figures drawn from runs: learning curves.", no_args_is_help=True)
app.add_typer(plot_app, name="plot")


def train_rl(
    method: str,
    task: str | None,
    data: Path | None,
    demos: int | None,
    out: Path,
    steps: int | None,
    seeds: str | None,
    resume: bool,
    workers: int,
    ray_address: str | None,
    action_hz: float | None,
    horizon: float | None,
    turn: bool | None,
    action: str | None,
    eval_every: int | None,
    eval_episodes: int | None,
    options: dict[str, object],
) -> None:
    """Parse the RL options of ``dime train``, run it with a progress bar per seed, report where it wrote; what is
    not given takes the defaults, or with ``--resume`` the run's own settings (:func:`dime_cli.rl.run.run_config`)."""
    from dime_cli.rl.run import run_config, train_run

    config = run_config(
        method,
        out,
        resume,
        task=task,
        steps=steps,
        seeds=seeds,
        data=None if data is None else str(data),
        demos=demos,
        workers=workers,
        ray_address=ray_address,
        action_hz=action_hz,
        horizon_s=horizon,
        turn=turn,
        action=action,
        eval_every=eval_every,
        eval_episodes=eval_episodes,
        algo=dict(options),
    )
    steps, task = config.steps, config.env.task
    with progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[info]}"),
        TimeElapsedColumn(),
    ) as bar:
        jobs = {s: bar.add_task(f"{method} {task} seed {s}", total=steps, info="") for s in config.seeds}

        def tick(seed: int, env_steps: int, row: dict[str, object]) -> None:
            ev = row.get("eval_success", "")
            info = f"return {row['train_return']}" + ("" if ev == "" else f", eval success {100 * float(ev):.0f}%")  # type: ignore[arg-type]
            bar.update(jobs[seed], completed=min(env_steps, steps), info=info)

        try:
            policies = train_run(config, out, resume, tick)
        except KeyboardInterrupt:
            from dime_cli import interrupts

            interrupts.note(f"{out} (every finished iteration; --resume continues it)")
            raise
    for p in policies:
        console.print(f"wrote {p}")
    console.print(
        f"progress CSVs under {out}/seed_*/progress.csv; draw them with 'dime plot curves {out} --out fig.png'"
    )


@plot_app.command("curves")
def curves(
    runs: list[Path] = typer.Argument(..., help="Run folders written by 'dime train ppo|bcrl|dapg|npg'."),
    out: Path = typer.Option(..., "--out", "-o", help="PNG to write."),
    baselines: bool = typer.Option(
        False,
        "--baselines",
        help="Also evaluate the hold and random baselines on each task, draw them and print their success.",
    ),
    trials: int = typer.Option(10, "--trials", min=1, help="--baselines: evaluation episodes per baseline."),
    metric: str = typer.Option(
        "eval", "--metric", help="eval: the mean action on the held-out seeds; train: the training rollouts' success."
    ),
    markdown: bool = typer.Option(
        False, "--markdown", help="Print the runs' summary as a Markdown table (docs/rl.md's results tables)."
    ),
) -> None:
    """The paper's Fig. 5: success rate against environment steps, mean +- 1 standard error over seeds."""
    from dime_cli.rl.curves import SUMMARY_COLUMNS, markdown_table, plot_curves, read_curve, summarize_run

    if out.suffix.lower() != ".png":
        raise DimeError(f"--out: expected a .png file, got '{out}'")
    lines: dict[str, dict[str, float]] = {}
    if baselines:
        from dime_cli.rl.evaluate import evaluate_rl

        for task in sorted({read_curve(r).task for r in runs}):
            lines[task] = {b: evaluate_rl(b, task, trials).success_rate for b in ("hold", "random")}
    plot_curves(runs, out, lines, metric=metric)
    summaries = [summarize_run(r) for r in runs]
    if markdown:
        print(markdown_table(summaries))
    else:
        table = Table(title="success on the held-out seeds (mean action) +- 1 standard error over seeds")
        for col in SUMMARY_COLUMNS:
            table.add_column(col)
        for s in summaries:
            table.add_row(*s.cells())
        console.print(table)
    for task, rates in lines.items():
        figures = ", ".join(f"{name} {100 * rate:.0f}%" for name, rate in rates.items())
        console.print(f"baselines on {task}, success on the held-out seeds 0-{trials - 1}: {figures}")
    console.print(f"wrote {out}")
