"""Interchange: adapters between usdface shots and the files other lip-sync tools, DCCs and engines use.

One module per format behind one registry (:mod:`usdface.interchange.registry`),
each a pure conversion between a file and a shot's composed track or baked
weights::

    from usdface import interchange
    interchange.export("shot/", "line.tsv")                  # format from the extension
    interchange.export("shot/", "line.json", "rhubarb-json")  # .json fits several formats
    imported = interchange.import_track("cues.xml")           # ImportedTrack: markers or phonemes
    interchange.import_shot("cues.xml", "shot2/", audio="take.wav")

``usdface export --list`` lists the formats; docs/INTERCHANGE.md describes them.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

from ..fileio import atomic_write_bytes
from ..pipeline import ShotOptions
from .model import ImportedTrack, ShotTrack
from .registry import Adapter, FormatError, adapter, adapters, resolve

if TYPE_CHECKING:
    from .livelink import ImportedAnimation

__all__ = [
    "Adapter",
    "FormatError",
    "ImportedTrack",
    "ShotTrack",
    "adapter",
    "adapters",
    "export",
    "import_animation",
    "import_shot",
    "import_track",
]


def export(shot: str | os.PathLike[str], path: str | os.PathLike[str], format: str | None = None) -> Path:
    """Write the shot (folder or ``shot.usda``) to ``path`` as ``format`` (default: from the extension)."""
    chosen = resolve(path, format, "export")
    return atomic_write_bytes(path, chosen.export_bytes(Path(shot)))


def import_track(path: str | os.PathLike[str], format: str | None = None, language: str | None = None) -> ImportedTrack:
    """The markers (or phonemes) a lip-sync file holds; ``language`` (an espeak-ng code) is the language spoken.

    Phone labels are ARPAbet in English (the default) and IPA in the other languages.
    """
    chosen = resolve(path, format, "import")
    if chosen.imports != "track":
        raise FormatError(f"format {chosen.name} holds animation curves, not a track; use import_animation")
    return chosen.read(_input(path), language=language)


def import_animation(path: str | os.PathLike[str], format: str | None = None) -> ImportedAnimation:
    """The animation curves a capture file holds (Live Link Face CSV)."""
    chosen = resolve(path, format, "import")
    if chosen.imports != "animation":
        raise FormatError(f"format {chosen.name} holds a track, not animation curves; use import_track")
    return chosen.read(_input(path))


def import_shot(
    path: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    format: str | None = None,
    audio: str | os.PathLike[str] | None = None,
    options: ShotOptions | None = None,
) -> Path:
    """Import ``path`` into a shot: a track makes (or remakes) the shot in ``out_dir``; curves become its animation layer.

    ``options.language`` is the language spoken (English by default): the shot records it, and a file's phone labels
    are read as ARPAbet in English, IPA in the other languages.
    """
    chosen = resolve(path, format, "import")
    if chosen.imports == "animation":
        from ..usd.shot import ShotPaths, open_shot
        from .livelink import apply_to_shot, read_csv

        shot = ShotPaths.of(out_dir).shot
        fps = int(round(open_shot(shot).GetTimeCodesPerSecond()))
        apply_to_shot(read_csv(_input(path), default_rate=fps), shot)
        return shot
    from .shot_import import shot_from_import

    language = options.language if options is not None else None
    return shot_from_import(chosen.read(_input(path), language=language), out_dir, audio=audio, options=options)


def _input(path: str | os.PathLike[str]) -> Path:
    from ..errors import InputFileError

    path = Path(path)
    if not path.is_file():
        raise InputFileError(f"no file at {path}")
    return path
