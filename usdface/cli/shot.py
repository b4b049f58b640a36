"""Shot commands: ``speak``, ``sync``, ``track``, ``bake`` and the ``edit`` group."""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Callable
from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

import typer

from ..errors import EditError
from . import params

if TYPE_CHECKING:
    from ..usd.edits import ShotEditor

T = TypeVar("T")

edit_app = typer.Typer(help="Edit a shot's viseme track non-destructively (writes edits.usda only, then re-bakes).", no_args_is_help=True)


class OutputFormat(str, Enum):
    json = "json"
    tsv = "tsv"


def _options(face: str, fps: int, visemes: str | None, reduction: int, interp: str, modifier: float, seed: int, expressions: bool,
             language: str | None = None, lexicon: Path | None = None):
    from ..pipeline import ShotOptions

    return ShotOptions(face=face, fps=fps, visemes=visemes, reduction=reduction, interpolation=interp, modifier=modifier, seed=seed,
                       expressions=expressions, language=language, lexicon=lexicon)


FACE = typer.Option("builtin", "--face", callback=params.face_value, help="'builtin', 'builtin:N' (a specific built-in head, N = 0, 1, 2) or a face asset .usd file.")
FPS = typer.Option(24, "--fps", callback=params.fps_value, help="Frames per second: 24, 25, 30, 48 or 60.")
VISEMES = typer.Option(None, "--visemes", callback=params.viseme_set_value, help="Viseme set (fd16, fd10, madsen4, sapi22, oculus15, polly, preston_blair, rhubarb); default from --reduction.")
REDUCTION = typer.Option(3, "--reduction", min=1, max=4, help="Reduction level 1-4 (1: fd16, 2: fd10, 3: fd10 + dropping rules, 4: madsen4).")
INTERP = typer.Option("linear", "--interp", callback=params.interpolator_value, help="Interpolator: linear or cohen_massaro.")
MODIFIER = typer.Option(1.0, "--modifier", min=0.0, max=1.0, help="Global articulation modifier M, 0..1.")
SEED = typer.Option(0, "--seed", min=0, help="Seed (>= 0) of the generated blinks and brow raises.")
EXPRESSIONS = typer.Option(True, "--expressions/--no-expressions", help="Generate blinks and brow raises.")
OUT = typer.Option(..., "-o", "--out", callback=params.output_folder, help="The shot folder to create or update.")
ENGINE = typer.Option("espeak-ng", "--engine", callback=params.engine_value, help="Speech synthesiser: espeak-ng or flite (English only).")
SPOKEN_LANGUAGE = typer.Option(None, "--language", help="The language of the line: an espeak-ng language code (fr, de, es, ru, hi, cmn, ...; see 'usdface languages'). Default: the language of --voice, else English.")
RECORDED_LANGUAGE = typer.Option(None, "--language", help="The language spoken: an espeak-ng language code (fr, de, es, ru, hi, cmn, ...; see 'usdface languages'). Default: English.")
LEXICON = typer.Option(None, "--lexicon", help="A pronunciation lexicon: CMU dictionary lines (WORD  PH ON EMES; IPA phones for another --language). Its entries win over the dictionary and the G2P.")


def speak(
    text: str = typer.Argument(..., help="The line to say."),
    out: Path = OUT,
    engine: str = ENGINE,
    voice: str | None = typer.Option(None, "--voice", help="Voice of the engine (espeak-ng: a voice or language code, '+f3' for a variant of the language's voice); default: the language's own voice."),
    language: str | None = SPOKEN_LANGUAGE,
    face: str = FACE, fps: int = FPS, visemes: str | None = VISEMES, reduction: int = REDUCTION,
    interp: str = INTERP, modifier: float = MODIFIER, seed: int = SEED, expressions: bool = EXPRESSIONS,
    lexicon: Path | None = LEXICON,
) -> None:
    """Synthesise TEXT and author its lip-sync shot in OUT (edits.usda is kept)."""
    from ..pipeline import speak as run

    options = _options(face, fps, visemes, reduction, interp, modifier, seed, expressions, language, lexicon)
    shot = run(text, out, engine=engine, voice=voice, options=options)
    typer.echo(str(shot))


def sync(
    audio: Path = typer.Argument(..., help="The recorded dialogue (WAV, FLAC, OGG, MP3, ...)."),
    out: Path = OUT,
    transcript: str | None = typer.Option(None, "--transcript", help="What is said: text, or a file holding it. Without it, phones are recognised."),
    language: str | None = RECORDED_LANGUAGE,
    face: str = FACE, fps: int = FPS, visemes: str | None = VISEMES, reduction: int = REDUCTION,
    interp: str = INTERP, modifier: float = MODIFIER, seed: int = SEED, expressions: bool = EXPRESSIONS,
    lexicon: Path | None = LEXICON,
) -> None:
    """Time recorded AUDIO and author its lip-sync shot in OUT (edits.usda is kept)."""
    from ..pipeline import sync as run

    options = _options(face, fps, visemes, reduction, interp, modifier, seed, expressions, language, lexicon)
    if transcript is not None:
        transcript = params.transcript_text(transcript)
    shot = run(audio, out, transcript=transcript, options=options)
    typer.echo(str(shot))


def track(
    shot: Path = typer.Argument(..., help="The shot.usda (or its folder)."),
    output_format: OutputFormat = typer.Option(OutputFormat.json, "--format", help="json or tsv."),
    include_deleted: bool = typer.Option(False, "--all", help="Also list deleted (inactive) markers."),
) -> None:
    """List the composed markers of a shot (orphaned edits are reported on stderr)."""
    from ..usd.shot import ShotPaths, open_shot
    from ..usd.track_prims import read_track

    paths = ShotPaths.of(shot)
    composed = read_track(open_shot(paths.shot), generated_layer=str(paths.track.resolve()))
    records = []
    for entry in composed.markers:
        if not entry.active and not include_deleted:
            continue
        m = entry.marker
        records.append({
            "name": m.name, "viseme": m.viseme, "start": m.start, "duration": m.duration,
            "phoneme": " ".join(m.phonemes), "word": m.word, "word_index": m.word_index,
            "intensity": m.intensity, "reduction": m.reduction, "reason": m.reason,
            "active": entry.active, "edited": bool(entry.edited_in),
        })
    if output_format is OutputFormat.json:
        typer.echo(json.dumps(records, indent=2))
    else:
        buffer = io.StringIO()
        if records:
            writer = csv.DictWriter(buffer, fieldnames=list(records[0]), delimiter="\t", lineterminator="\n")
            writer.writeheader()
            writer.writerows(records)
        typer.echo(buffer.getvalue(), nl=False)
    for orphan in composed.orphans:
        typer.echo(f"orphaned edit: {orphan.path} in {', '.join(orphan.layers)} (its marker is no longer generated; kept)", err=True)


def bake(shot: Path = typer.Argument(..., help="The shot.usda (or its folder).")) -> None:
    """Re-bake anim.usdc from the composed track."""
    from ..usd.bake import bake as run

    result = run(shot)
    typer.echo(f"{result.anim}: {result.frames} frames x {len(result.channels)} channels at {result.fps:g} fps")


# A command-line edit applies to whatever edits.usda holds when it is saved:
# when another edit lands first, it is applied again on top (this many tries).
EDIT_ATTEMPTS = 5


def _apply_edit(shot: Path, change: Callable[[ShotEditor], T]) -> T:
    """Open ``shot``, make ``change``, save; redo it on top of an edit that landed meanwhile."""
    from ..errors import EditConflictError
    from ..usd.edits import ShotEditor

    for attempt in range(1, EDIT_ATTEMPTS + 1):
        editor = ShotEditor(shot)
        result = change(editor)
        try:
            editor.save()
            return result
        except EditConflictError:
            if attempt == EDIT_ATTEMPTS:
                raise
    raise AssertionError("unreachable")


@edit_app.command("retime")
def edit_retime(
    shot: Path, marker: str,
    start: float | None = typer.Option(None, "--start", help="New start in seconds."),
    duration: float | None = typer.Option(None, "--duration", help="New duration in seconds."),
    trim: bool = typer.Option(False, "--trim", help="Shorten the neighbours it would overlap instead of refusing."),
) -> None:
    """Move MARKER and/or change its duration."""
    if start is None and duration is None:
        raise EditError("give --start and/or --duration")
    _trimmable_edit(shot, lambda editor: editor.retime(marker, start=start, duration=duration, trim=trim), trim)


@edit_app.command("delete")
def edit_delete(shot: Path, marker: str) -> None:
    """Delete MARKER (deactivate it; 'restore' undoes it)."""
    _apply_edit(shot, lambda editor: editor.delete(marker))


@edit_app.command("restore")
def edit_restore(shot: Path, marker: str) -> None:
    """Undo a delete of MARKER, or bring back a marker the reduction pass dropped."""
    _apply_edit(shot, lambda editor: editor.restore(marker))


@edit_app.command("replace")
def edit_replace(shot: Path, marker: str, viseme: str) -> None:
    """Show VISEME for MARKER."""
    _apply_edit(shot, lambda editor: editor.replace_viseme(marker, viseme))


@edit_app.command("intensity")
def edit_intensity(shot: Path, marker: str, value: float) -> None:
    """Set the articulation of MARKER to VALUE (0..1)."""
    _apply_edit(shot, lambda editor: editor.set_intensity(marker, value))


@edit_app.command("insert")
def edit_insert(
    shot: Path, viseme: str,
    start: float = typer.Option(..., "--start"), duration: float = typer.Option(..., "--duration"),
    name: str | None = typer.Option(None, "--name", help="Prim name (default: ins_<viseme>)."),
    intensity: float = typer.Option(1.0, "--intensity"),
) -> None:
    """Insert a new marker showing VISEME."""
    typer.echo(_apply_edit(shot, lambda editor: editor.insert_viseme(viseme, start, duration, intensity=intensity, name=name)))


@edit_app.command("expression")
def edit_expression(
    shot: Path, expression: str,
    start: float = typer.Option(..., "--start"), duration: float = typer.Option(..., "--duration"),
    weight: float = typer.Option(1.0, "--weight"), ramp: float = typer.Option(0.15, "--ramp"),
    name: str | None = typer.Option(None, "--name"),
) -> None:
    """Add an EXPRESSION key (e.g. smileClosed, browRaise, blink)."""
    typer.echo(_apply_edit(shot, lambda editor: editor.add_expression_key(expression, start, duration, weight=weight, ramp=ramp, name=name)))


# What the command line adds to an editor's refusal of an overlap: the flag that trims instead.
TRIM_HINT = "; or pass --trim to shorten the neighbours"


def _trimmable_edit(shot: Path, change: Callable[[ShotEditor], T], trim: bool) -> T:
    """:func:`_apply_edit` of an edit that moves markers: an overlap refused without ``--trim`` names the flag."""
    from ..errors import OverlapError

    try:
        return _apply_edit(shot, change)
    except OverlapError as exc:
        if not trim:
            raise OverlapError(f"{exc}{TRIM_HINT}") from exc
        raise


@edit_app.command("word")
def edit_word(
    shot: Path,
    index: int = typer.Argument(..., help="The word's index (the word_index that usdface track prints)."),
    text: str | None = typer.Option(None, "--text", help="New text of the word (one word or several): only its stretch is aligned or spoken again."),
    phonemes: str | None = typer.Option(None, "--phonemes", help="The word's pronunciation (ARPAbet, 'T S AA K'; IPA phones in another language)."),
    lexicon: Path | None = typer.Option(None, "--lexicon", help="A pronunciation lexicon for the new words; with --phonemes the pronunciation is also stored in it."),
    shift: float | None = typer.Option(None, "--shift", help="Move the word with its phonemes by this many seconds."),
    start: float | None = typer.Option(None, "--start", help="Move the word with its phonemes to start here (seconds)."),
    trim: bool = typer.Option(False, "--trim", help="Shorten the neighbours it would overlap instead of refusing."),
) -> None:
    """Retype word INDEX (--text, --phonemes) or move it with its phonemes (--shift, --start)."""
    retyping = text is not None or phonemes is not None
    moving = shift is not None or start is not None
    if retyping == moving or (shift is not None and start is not None):
        raise EditError("give --text and/or --phonemes to retype the word, or one of --shift and --start to move it")
    if moving:
        if lexicon is not None:
            raise EditError("--lexicon goes with --text or --phonemes, not with a move")
        _trimmable_edit(shot, lambda editor: editor.move_word(index, shift=shift, start=start, trim=trim), trim)
        return
    from .. import rework
    from ..speech.lexicon import add_entry, read_lexicon
    from ..usd.shot import ShotPaths, open_shot
    from ..usd.track_prims import read_track

    loaded, word = None, text
    if lexicon is not None:
        if phonemes is not None:
            _check_writable(lexicon)  # before the edit, so a lexicon that cannot take the entry changes nothing
        paths = ShotPaths.of(shot)
        composed = read_track(open_shot(paths.shot), generated_layer=str(paths.track.resolve()))
        word = rework.word_text(composed, index) if text is None else text
        if phonemes is None or lexicon.exists():  # --phonemes creates the lexicon it stores the pronunciation in
            loaded = read_lexicon(lexicon, language=composed.info.language)
    replaced = _apply_edit(shot, lambda editor: rework.retype_word(editor, index, text=text, phonemes=phonemes, lexicon=loaded))
    if phonemes is not None and lexicon is not None and word is not None:
        add_entry(lexicon, word, phonemes, language=composed.info.language)
        typer.echo(f"{lexicon}: {word} {phonemes}", err=True)
    typer.echo(" ".join(replaced.added))


def _check_writable(lexicon: Path) -> None:
    """Refuse (OutputError) a lexicon file that cannot be written: a folder, or in a folder or file without write access."""
    import os

    from ..errors import OutputError
    from ..fileio import check_output_path

    check_output_path(lexicon, folder=False)
    folder = lexicon.parent if str(lexicon.parent) else Path(".")
    if not folder.is_dir() or not os.access(folder, os.W_OK) or (lexicon.exists() and not os.access(lexicon, os.W_OK)):
        raise OutputError(f"the lexicon {lexicon} cannot be written (its folder must exist and both be writable); nothing was changed")


@edit_app.command("range")
def edit_range(
    shot: Path,
    start: float = typer.Option(..., "--from", help="Start of the span in seconds: markers starting here or later move."),
    end: float = typer.Option(..., "--to", help="End of the span in seconds: markers starting before it move."),
    shift: float = typer.Option(..., "--shift", help="Seconds to move them by (negative: earlier)."),
    trim: bool = typer.Option(False, "--trim", help="Shorten the neighbours they would overlap instead of refusing."),
) -> None:
    """Move every marker that starts within --from..--to by --shift seconds."""
    _trimmable_edit(shot, lambda editor: editor.shift_range(start, end, shift, trim=trim), trim)


@edit_app.command("options")
def edit_options(
    shot: Path,
    reduction: int | None = typer.Option(None, "--reduction", min=1, max=4, help="Reduction level 1-4."),
    interp: str | None = typer.Option(None, "--interp", callback=params.interpolator_value, help="Interpolator: linear or cohen_massaro."),
    modifier: float | None = typer.Option(None, "--modifier", min=0.0, max=1.0, help="Global articulation modifier M, 0..1."),
    visemes: str | None = VISEMES,
) -> None:
    """Derive and bake the track again with other options, keeping the edits (orphaned ones are listed on stderr)."""
    from ..rework import rederive

    if reduction is None and interp is None and modifier is None and visemes is None:
        raise EditError("give at least one of --reduction, --interp, --modifier and --visemes")
    result = rederive(shot, reduction=reduction, interpolation=interp, modifier=modifier, visemes=visemes)
    info = result.info
    typer.echo(f"{info.viseme_set}, reduction {info.reduction}, {info.interpolation}, modifier {info.modifier:g}")
    for warning in result.warnings:
        typer.echo(f"usdface: warning: {warning}", err=True)
    for orphan in result.orphans:
        typer.echo(f"orphaned edit: {orphan.path} in {', '.join(orphan.layers)} (it no longer applies; kept)", err=True)
