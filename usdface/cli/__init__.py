"""The ``usdface`` command line.

Each command group lives in its own module, listed in :data:`COMMANDS`;
a run builds the app (:func:`command_line`) with only the command its
arguments name, so it imports no other command's module (help, the usage
and an unknown command get them all). ``main`` is the one boundary for errors: a
:class:`~usdface.errors.UsdFaceError` becomes a one-line message and its
class's exit status (the table in :mod:`usdface.errors`), Ctrl-C exits with
130, and anything unexpected prints a short message with the path of a full
log and exits with 70. ``-vv`` shows tracebacks instead.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import tempfile
import time
import traceback
from collections.abc import Iterable, Sequence
from importlib import import_module
from pathlib import Path
from typing import TYPE_CHECKING

import typer

from .. import __version__
from ..errors import UsdFaceError
from ..progress import reporting

if TYPE_CHECKING:
    from rich.progress import TaskID

# Each command, in the order help lists them: the module of this package that
# defines it and its function (or, for a group, its typer.Typer).
COMMANDS: dict[str, tuple[str, str]] = {
    "env": ("env", "env"),
    "languages": ("languages", "languages"),
    "face": ("face", "face_app"),
    "render": ("render", "render"),
    "phonemes": ("phonemes", "phonemes"),
    "speak": ("shot", "speak"),
    "sync": ("shot", "sync"),
    "track": ("shot", "track"),
    "bake": ("shot", "bake"),
    "edit": ("shot", "edit_app"),
    "export": ("interchange", "export"),
    "import": ("interchange", "import_"),
    "batch": ("batch", "batch"),
    "lexicon": ("lexicon", "lexicon_app"),
    "studio": ("studio", "studio"),
}


def command_line(commands: Iterable[str] = COMMANDS) -> typer.Typer:
    """The ``usdface`` app with ``commands`` (default: all); only their modules are imported."""
    app = typer.Typer(
        name="usdface",
        help="Speech to facial animation authored as Pixar USD.",
        no_args_is_help=True,
        add_completion=False,
        pretty_exceptions_enable=False,
    )
    for name in commands:
        module, attribute = COMMANDS[name]
        target = getattr(import_module(f".{module}", __name__), attribute)
        if isinstance(target, typer.Typer):
            app.add_typer(target, name=name)
        else:
            app.command(name)(target)
    app.callback()(_root)
    return app


def named_commands(argv: Sequence[str]) -> tuple[str, ...]:
    """The commands a run of ``argv`` may need: the one it names, else all (for the usage and its errors).

    The root options take no values, so the first argument that is not an
    option names the command.
    """
    first = next((argument for argument in argv if not argument.startswith("-")), None)
    return (first,) if first in COMMANDS else tuple(COMMANDS)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"usdface {__version__}")
        raise typer.Exit()


def _root(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version and exit."),
    verbose: int = typer.Option(0, "--verbose", "-v", count=True, help="More log output (-v info, -vv debug)."),
) -> None:
    """Speech to facial animation authored as Pixar USD."""
    global _verbosity
    _verbosity = verbose
    level = logging.WARNING - 10 * min(verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")


EXIT_INTERNAL = 70
EXIT_INTERRUPTED = 130
_verbosity = 0


def crash_log(exc: BaseException) -> Path:
    """Write the traceback of an unexpected error to a log file and return its path."""
    from ..cache import cache_dir

    text = f"usdface {__version__}\nargv: {sys.argv!r}\n\n" + "".join(traceback.format_exception(exc))
    for folder in (cache_dir() / "logs", Path(tempfile.gettempdir())):
        try:
            folder.mkdir(parents=True, exist_ok=True)
            path = folder / f"usdface-crash-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}.log"
            path.write_text(text, encoding="utf-8")
            return path
        except OSError:
            continue
    return Path("(no writable log folder)")


class TerminalProgress:
    """Progress of long steps as one line on standard error (only on a terminal)."""

    def __init__(self) -> None:
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

        self._progress = Progress(SpinnerColumn(), TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                                  TimeElapsedColumn(), console=Console(stderr=True), transient=True)
        self._tasks: list[TaskID] = []

    def begin(self, description: str, total: int | None) -> None:
        if not self._tasks:
            self._progress.start()
        self._tasks.append(self._progress.add_task(description, total=total))

    def advance(self, done: int) -> None:
        if self._tasks:
            self._progress.update(self._tasks[-1], completed=done)

    def end(self) -> None:
        self._progress.remove_task(self._tasks.pop())
        if not self._tasks:
            self._progress.stop()


def run(argv: list[str] | None = None) -> int:
    """Run the command line on ``argv`` (default: ``sys.argv[1:]``) and return its exit status."""
    global _verbosity
    _verbosity = 0
    argv = sys.argv[1:] if argv is None else argv
    progress = reporting(TerminalProgress()) if sys.stderr.isatty() else contextlib.nullcontext()
    try:
        app = command_line(named_commands(argv))
        with progress:
            result = app(args=argv, prog_name="usdface", standalone_mode=False)
        if result == EXIT_INTERRUPTED:  # typer returns Ctrl-C as this exit status
            return _interrupted()
        return result if isinstance(result, int) else 0
    except UsdFaceError as exc:
        if _verbosity >= 2:
            traceback.print_exception(exc)
        message = " ".join(str(exc).split()) or type(exc).__name__
        typer.echo(f"usdface: error: {message}", err=True)
        return exc.exit_code
    except (typer.Abort, KeyboardInterrupt):
        return _interrupted()
    except typer.Exit as exc:
        return exc.exit_code
    except typer.TyperException as exc:  # typer's own errors (click prints its usage errors itself)
        typer.echo(f"usdface: error: {exc.format_message()}", err=True)
        return exc.exit_code
    except Exception as exc:  # the boundary: anything unexpected is a bug, reported with a log
        if _verbosity >= 2:
            traceback.print_exception(exc)
        log_path = crash_log(exc)
        typer.echo(f"usdface: internal error ({type(exc).__name__}: {str(exc)[:200]}); full log in {log_path}", err=True)
        return EXIT_INTERNAL


def _interrupted() -> int:
    typer.echo("usdface: interrupted; no partial files were left", err=True)
    return EXIT_INTERRUPTED


def main() -> None:
    """Console-script entry point."""
    sys.exit(run())
