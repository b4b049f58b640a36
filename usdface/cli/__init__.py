"""The ``usdface`` command line.

Each command group lives in its own module and is added to :data:`app`
here; ``main`` turns :class:`~usdface.errors.UsdFaceError` into a one-line
message and exit status 1 instead of a traceback.
"""

from __future__ import annotations

import logging
import sys

import typer

from .. import __version__
from ..errors import UsdFaceError
from . import env as _env
from . import batch as _batch
from . import face as _face
from . import interchange as _interchange
from . import render as _render
from . import phonemes as _phonemes
from . import shot as _shot
from . import studio as _studio

app = typer.Typer(
    name="usdface",
    help="Speech to facial animation authored as Pixar USD.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
app.command("env")(_env.env)
app.add_typer(_face.face_app, name="face")
app.command("render")(_render.render)
app.command("phonemes")(_phonemes.phonemes)
app.command("speak")(_shot.speak)
app.command("sync")(_shot.sync)
app.command("track")(_shot.track)
app.command("bake")(_shot.bake)
app.add_typer(_shot.edit_app, name="edit")
app.command("studio")(_studio.studio)
app.command("export")(_interchange.export)
app.command("import")(_interchange.import_)
app.command("batch")(_batch.batch)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"usdface {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version and exit."),
    verbose: int = typer.Option(0, "--verbose", "-v", count=True, help="More log output (-v info, -vv debug)."),
) -> None:
    """Speech to facial animation authored as Pixar USD."""
    level = logging.WARNING - 10 * min(verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")


def main() -> None:
    """Console-script entry point."""
    try:
        app()
    except UsdFaceError as exc:
        typer.echo(f"usdface: error: {exc}", err=True)
        sys.exit(1)
