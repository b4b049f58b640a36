"""Option values checked when the command line is parsed, shared by the commands.

Each check turns a bad value into a usage error (exit status 2) that names
the option and what it accepts, before any work starts.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import typer

from ..errors import UsdFaceError
from ..fileio import check_output_path
from ..textfile import text_or_file

# A transcript file larger than this is refused (about 20 hours of speech).
MAX_TRANSCRIPT_BYTES = 2_000_000


def _one_of(values: Callable[[], Sequence[object]], what: str) -> Callable[[object], object]:
    """A callback accepting only ``values()`` (looked up when the option is parsed)."""

    def check(value: object) -> object:
        if value is None:
            return None
        known = tuple(values())
        if value not in known:
            raise typer.BadParameter(f"{value!r} is not a known {what}; use one of {', '.join(map(str, known))}")
        return value

    return check


def _fps() -> Sequence[int]:
    from ..usd.shot import SUPPORTED_FPS

    return SUPPORTED_FPS


def _viseme_sets() -> Sequence[str]:
    from ..visemes import viseme_sets

    return viseme_sets()


def _interpolators() -> Sequence[str]:
    from ..interpolation import interpolators

    return interpolators()


def _engines() -> Sequence[str]:
    from ..speech.engines import engines

    return tuple(engines())


fps_value = _one_of(_fps, "supported frame rate")
viseme_set_value = _one_of(_viseme_sets, "viseme set")
interpolator_value = _one_of(_interpolators, "interpolator")
engine_value = _one_of(_engines, "speech engine")


def face_value(value: str) -> str:
    """``--face``: 'builtin', 'builtin:N' with N a built-in variant, or an existing asset file."""
    from ..pipeline import parse_face

    try:
        parse_face(value)
    except UsdFaceError as exc:
        raise typer.BadParameter(str(exc)) from exc
    return value


def output_folder(value: Path) -> Path:
    """``-o`` of a command that writes a folder: not a file, no over-long name component."""
    try:
        return check_output_path(value, folder=True)
    except UsdFaceError as exc:
        raise typer.BadParameter(str(exc)) from exc


def output_file(value: Path | None) -> Path | None:
    """``-o`` of a command that writes one file: not a folder, no over-long name component."""
    if value is None:
        return None
    try:
        return check_output_path(value, folder=False)
    except UsdFaceError as exc:
        raise typer.BadParameter(str(exc)) from exc


# The extensions USD writes a layer to (.usd is binary, like .usdc).
USD_SUFFIXES = (".usda", ".usdc", ".usd")


def usd_output_file(value: Path, option: str | None = None) -> Path:
    """``-o`` of a command that writes a USD file: a name ending in one of ``USD_SUFFIXES``, not a folder.

    ``option`` names the option in the usage error when the check runs in a command's body.
    """
    if value.is_dir():
        raise typer.BadParameter(f"{value} is a folder; give a file name to write (for example {value / 'face.usdc'})", param_hint=option)
    try:
        value = check_output_path(value, folder=False)
    except UsdFaceError as exc:
        raise typer.BadParameter(str(exc), param_hint=option) from exc
    if value.suffix.lower() not in USD_SUFFIXES:
        raise typer.BadParameter(f"{value} is not a USD file name; USD writes .usda (text), .usdc or .usd (binary)", param_hint=option)
    return value


def transcript_text(value: str) -> str:
    """A transcript given inline or as a file (read as UTF-8 or by its byte-order mark)."""
    return text_or_file(value, max_bytes=MAX_TRANSCRIPT_BYTES)


def language_code(value: str | None) -> str:
    """The espeak-ng code of a ``--language`` value (English when None); an unknown one is an OptionError naming close matches."""
    from ..track import DEFAULT_LANGUAGE

    if value is None:
        return DEFAULT_LANGUAGE
    from ..languages import language

    return language(value).code
