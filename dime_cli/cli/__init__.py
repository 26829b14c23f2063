"""The ``dime`` command: a thin Typer layer over the Python API.

Each subcommand lives in its own module and only parses options, then calls one public function.
"""

from __future__ import annotations

import os
import signal
import sys
import warnings

import typer
from typer._click.exceptions import ClickException  # Typer's bundled click: its usage errors

from dime_cli import __version__, interrupts
from dime_cli import console as out
from dime_cli.cli.argv import fill_optional_values
from dime_cli.cli.help_format import hide_flag_types
from dime_cli.errors import DimeError
from dime_cli.thirdparty import collect_warnings, notes, quiet_third_party

hide_flag_types()
app = typer.Typer(
    name="dime",
    help="Dexterous Imitation Made Easy: teleoperate an Allegro hand from one RGB camera, "
    "record MCAP demonstrations and learn in-hand skills from them.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"dime {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version."),
    plain: bool = typer.Option(
        False,
        "--plain",
        help="Plain line-oriented output (no colour, boxes or live redraw); the default when stdout is not a terminal.",
    ),
) -> None:
    """Dexterous Imitation Made Easy."""
    if plain:
        out.set_plain(True)


def _register() -> None:
    """Import the command modules; each registers its commands on ``app``."""
    from dime_cli.cli import bench, calibrate, can, landmarks, learn, record, replay, rl, sim, teleop  # noqa: F401
    from dime_cli.cli.checks import install_range_checks

    install_range_checks(app)


def _error(text: str) -> None:
    """One line on stderr: ``error: ...``."""
    from rich.markup import escape

    out.console(stderr=True).print(f"[bold red]error:[/] {escape(text)}", highlight=False, soft_wrap=True)


def _usage_line(exc: ClickException) -> str:
    """A usage error (unknown option, bad value, out of range) as one line naming the option."""
    text = " ".join(exc.format_message().split())
    param = getattr(exc, "param", None)
    message = getattr(exc, "message", "")
    if param is not None and message and getattr(param, "opts", None):  # "--duration: must be > 0, got -1"
        flag = next((o for o in param.opts if o.startswith("--")), param.opts[0])
        return f"{flag}: {' '.join(message.split())}"
    ctx = getattr(exc, "ctx", None)
    where = f" (see {ctx.command_path} --help)" if ctx is not None else ""
    return f"{text}{where}"


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``dime`` console script: one line and exit 2 for bad input, 130 after Ctrl-C."""
    quiet_third_party()
    out.set_plain(None)
    interrupts.reset()
    interrupts.install()
    argv = fill_optional_values(sys.argv[1:] if argv is None else list(argv))
    code = 0
    try:
        _register()  # inside: a Ctrl-C while the commands' modules load is an interrupt like any other
        with collect_warnings():
            app(args=argv, prog_name="dime", standalone_mode=False)
    except DimeError as exc:
        if interrupts.interrupted():  # an error raised while Ctrl-C unwinds is the interrupt's doing
            code = 130
        else:
            _error(str(exc))
            code = exc.exit_code
    except KeyboardInterrupt:
        interrupts.note()
        code = 130
    except typer.Exit as exc:
        code = exc.exit_code
    except typer.Abort:
        interrupts.note()
        code = 130
    except ClickException as exc:  # usage errors: an unknown option, a bad value, a number out of range
        _error(_usage_line(exc))
        code = exc.exit_code
    except Exception:
        # Some libraries turn a Ctrl-C into an error of their own (daqp: a ValueError): after Ctrl-C it is the
        # interrupt, not a bug to show.
        if not interrupts.interrupted():
            raise
        code = 130
    if interrupts.interrupted() and code in (0, 1):
        code = 130
    for line in notes():
        out.console(stderr=True).print(f"note: {line}", markup=False, highlight=False, soft_wrap=True)
    if code == 130:
        out.console(stderr=True).print(
            f"interrupted: {interrupts.summary() or 'nothing was saved'}",
            markup=False,
            highlight=False,
            soft_wrap=True,
        )
    sys.stdout.flush()
    sys.stderr.flush()
    return code


def run() -> None:
    """The console script: :func:`main`, then exit with its code.

    Once a command has ended without an interrupt, Ctrl-C is ignored: the work is done and saved, and a late
    signal would only kill the shutdown (exit -2).

    After a handled Ctrl-C the process ends with ``os._exit(130)`` once the output is flushed: CPython (with
    libraries such as torch loaded) can otherwise re-deliver SIGINT at shutdown and end with -2 instead of 130.
    The atexit handlers are run first (multiprocessing's, which releases a worker pool's semaphores).
    """
    code = main()
    if code == 130:
        import atexit

        with warnings.catch_warnings():  # the pools' clean-up must not print its own warnings after ours
            warnings.simplefilter("ignore")
            atexit._run_exitfuncs()  # multiprocessing's clean-up (worker pools, their semaphores) and the like
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(130)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the command is over: a Ctrl-C now would only kill the shutdown
    sys.exit(code)


if __name__ == "__main__":
    run()
