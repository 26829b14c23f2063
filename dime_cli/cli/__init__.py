"""The ``dime`` command: a thin Typer layer over the Python API.

Each subcommand lives in its own module and only parses options, then calls one public function.
"""

from __future__ import annotations

import sys

import typer
from rich.console import Console

from dime_cli import __version__
from dime_cli.errors import DimeError

app = typer.Typer(
    name="dime",
    help="Dexterous Imitation Made Easy: teleoperate an Allegro hand from one RGB camera, "
    "record MCAP demonstrations and learn in-hand skills from them.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
err_console = Console(stderr=True)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"dime {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version."),
) -> None:
    """Dexterous Imitation Made Easy."""


def _register() -> None:
    # Imported here so that `dime --help` stays fast and each command module stays independent.
    from dime_cli.cli import bench, sim  # noqa: F401

    for name in ("calibrate", "teleop", "record", "replay", "can", "learn"):
        try:
            __import__(f"dime_cli.cli.{name}")
        except ModuleNotFoundError as exc:  # a command module not written yet, or an optional extra missing
            if exc.name != f"dime_cli.cli.{name}":
                raise


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``dime`` console script."""
    _register()
    try:
        app(args=argv, standalone_mode=False)
    except DimeError as exc:
        err_console.print(f"[bold red]error:[/] {exc}", highlight=False, soft_wrap=True)
        return exc.exit_code
    except KeyboardInterrupt:
        err_console.print("[yellow]interrupted[/]")
        return 130
    except typer.Exit as exc:
        return exc.exit_code
    except typer.Abort:
        err_console.print("[yellow]aborted[/]")
        return 1
    except Exception as exc:  # click usage errors
        import click

        if isinstance(exc, click.ClickException):
            exc.show()
            return exc.exit_code
        raise
    return 0


if __name__ == "__main__":
    sys.exit(main())
