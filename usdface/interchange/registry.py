"""The registry of interchange formats: one adapter per format, chosen by name or file extension.

An :class:`Adapter` names a format and how to convert: ``export`` turns a
shot folder into the file's bytes, ``read`` turns a file into an
:class:`~usdface.interchange.model.ImportedTrack` (or, for ``animation``
formats, an :class:`~usdface.interchange.livelink.ImportedAnimation`).
Adapters are looked up lazily, so importing the registry loads no format
module.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import UsdFaceError


class FormatError(UsdFaceError):
    """An interchange format name or file extension is unknown, ambiguous or not supported that way."""

    exit_code = 2


@dataclass(frozen=True)
class Adapter:
    """One interchange format."""

    name: str
    title: str
    suffixes: tuple[str, ...]
    module: str
    exporter: str | None = None  # function (shot folder: Path) -> bytes
    reader: str | None = None  # function (path: Path) -> ImportedTrack | ImportedAnimation
    imports: str = "track"  # "track" or "animation"
    phone_labels: bool = False  # its reader takes language= (phone labels are ARPAbet in English, IPA otherwise)

    def _function(self, name: str) -> Callable[..., Any]:
        return getattr(importlib.import_module(f"{__package__}.{self.module}"), name)

    @property
    def can_export(self) -> bool:
        return self.exporter is not None

    @property
    def can_import(self) -> bool:
        return self.reader is not None

    def export_bytes(self, shot: Path) -> bytes:
        """The file content for the shot in ``shot``."""
        if self.exporter is None:
            raise FormatError(f"format {self.name} ({self.title}) is import-only")
        return self._function(self.exporter)(shot)

    def read(self, path: Path, language: str | None = None) -> Any:
        """What the file at ``path`` holds; ``language`` (an espeak-ng code) says how to read phone labels."""
        if self.reader is None:
            raise FormatError(f"format {self.name} ({self.title}) is export-only")
        if language is not None and self.phone_labels:
            return self._function(self.reader)(path, language=language)
        return self._function(self.reader)(path)


ADAPTERS: tuple[Adapter, ...] = (
    Adapter("rhubarb-tsv", "Rhubarb Lip Sync TSV", (".tsv",), "rhubarb", "export_tsv", "read_tsv"),
    Adapter("rhubarb-json", "Rhubarb Lip Sync JSON", (".json",), "rhubarb", "export_json", "read_json"),
    Adapter("rhubarb-xml", "Rhubarb Lip Sync XML", (".xml",), "rhubarb", "export_xml", "read_xml"),
    Adapter("papagayo", "Papagayo / Papagayo-NG lip-sync document", (".pgo",), "papagayo", "export_pgo", "read_pgo"),
    Adapter("moho", "MOHO (Anime Studio) switch data", (".dat",), "moho", "export_dat"),
    Adapter("textgrid", "Praat TextGrid (words and phones tiers)", (".textgrid",), "textgrid", "export_textgrid", "read_textgrid",
            phone_labels=True),
    Adapter("azure", "Azure Speech viseme events (JSON)", (".json",), "azure", reader="read_events"),
    Adapter("polly", "Amazon Polly speech marks (JSON lines)", (".marks", ".jsonl", ".json"), "polly", reader="read_marks"),
    Adapter("livelink", "Live Link Face CSV (ARKit curves)", (".csv",), "livelink", "export_csv", "read_csv", imports="animation"),
    Adapter("gltf", "glTF 2.0 binary (face, morph targets, animation)", (".glb",), "gltf", "export_bytes"),
    Adapter("srt", "SubRip captions of the words", (".srt",), "captions", "export_srt"),
    Adapter("webvtt", "WebVTT captions of the words", (".vtt",), "captions", "export_webvtt"),
)


def adapters() -> tuple[Adapter, ...]:
    """Every registered format."""
    return ADAPTERS


def adapter(name: str) -> Adapter:
    """The adapter called ``name``."""
    for candidate in ADAPTERS:
        if candidate.name == name:
            return candidate
    raise FormatError(f"unknown format {name!r} (known: {', '.join(a.name for a in ADAPTERS)})")


def resolve(path: str | os.PathLike[str], format: str | None, direction: str) -> Adapter:
    """The adapter for ``path``: ``format`` if given, else the one adapter whose extension it has.

    ``direction`` is ``"export"`` or ``"import"``: only adapters that convert
    that way are considered for an extension.
    """
    if format:
        chosen = adapter(format)
        if direction == "export" and not chosen.can_export:
            raise FormatError(f"format {chosen.name} ({chosen.title}) is import-only")
        if direction == "import" and not chosen.can_import:
            raise FormatError(f"format {chosen.name} ({chosen.title}) is export-only")
        return chosen
    suffix = Path(path).suffix.lower()
    usable = [a for a in ADAPTERS if (a.can_export if direction == "export" else a.can_import)]
    matches = [a for a in usable if suffix in a.suffixes]
    if len(matches) == 1:
        return matches[0]
    if not matches:
        raise FormatError(f"no format to {direction} has the extension {suffix or '(none)'} of {path}; give --format")
    raise FormatError(f"the extension {suffix} of {path} fits {', '.join(a.name for a in matches)}; give --format")
