"""``usdface export`` and ``usdface import``: shots to and from other tools' files."""

from __future__ import annotations

from pathlib import Path

import typer

from . import params


def export(
    shot: Path | None = typer.Argument(None, help="The shot.usda (or its folder)."),
    out: Path | None = typer.Option(None, "-o", "--out", callback=params.output_file, help="The file to write (its extension picks the format when unambiguous)."),
    format: str | None = typer.Option(None, "--format", help="The format (see --list)."),
    list_formats: bool = typer.Option(False, "--list", help="List the formats and exit."),
) -> None:
    """Write SHOT's track or animation as another tool's file (Rhubarb, Papagayo, TextGrid, glTF, captions, ...)."""
    from .. import interchange

    if list_formats:
        for adapter in interchange.adapters():
            ways = "/".join(w for w, ok in (("export", adapter.can_export), ("import", adapter.can_import)) if ok)
            typer.echo(f"{adapter.name:<13} {' '.join(adapter.suffixes):<20} {ways:<14} {adapter.title}")
        return
    if shot is None or out is None:
        raise typer.BadParameter("give SHOT and -o FILE (or --list)")
    typer.echo(str(interchange.export(shot, out, format)))


def import_(
    source: Path = typer.Argument(..., help="The file to import (Rhubarb, Papagayo, TextGrid, Azure, Polly, Live Link Face)."),
    out: Path = typer.Option(..., "-o", "--out", callback=params.output_folder, help="The shot folder to create or update (an existing shot for Live Link Face curves)."),
    format: str | None = typer.Option(None, "--format", help="The format (see 'usdface export --list'); default from the extension."),
    audio: Path | None = typer.Option(None, "--audio", help="The dialogue; default: the sound the file names, else the shot's own dialogue.wav when OUT is a shot, else silence."),
    face: str = typer.Option("builtin", "--face", callback=params.face_value, help="'builtin', 'builtin:N' or a face asset .usd file."),
    fps: int = typer.Option(24, "--fps", callback=params.fps_value, help="Frames per second (24, 25, 30, 48, 60); a Papagayo file's own rate when left at 24."),
    reduction: int = typer.Option(3, "--reduction", min=1, max=4, help="Reduction level 1-4 for files that carry phonemes (TextGrid)."),
    interp: str = typer.Option("linear", "--interp", callback=params.interpolator_value, help="Interpolator: linear or cohen_massaro."),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed of the generated blinks and brow raises."),
    expressions: bool = typer.Option(True, "--expressions/--no-expressions", help="Generate blinks and brow raises."),
    language: str | None = typer.Option(None, "--language", help="The language spoken: an espeak-ng language code (fr, de, ru, ...; see 'usdface languages'); the shot records it, and phone labels (TextGrid) are read as IPA in any language but English. Default: English."),
) -> None:
    """Make a shot from another tool's lip-sync file, or add captured curves to a shot."""
    from .. import interchange
    from ..pipeline import ShotOptions

    options = ShotOptions(face=face, fps=fps, reduction=reduction, interpolation=interp, seed=seed, expressions=expressions, language=language)
    typer.echo(str(interchange.import_shot(source, out, format=format, audio=audio, options=options)))
