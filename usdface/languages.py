"""The languages usdface speaks and lip-syncs: every language espeak-ng lists.

A language is named by its espeak-ng code (``fr-fr``, ``de``, ``cmn``,
``pt-br`` ...), by one of the other codes its voice file lists (``fr``,
``en``), by its voice identifier (``roa/fr``) or by its name (``French
(France)``), in any case. The voices come from the installed espeak-ng's
voice files (``espeak-ng-data/lang/``), read once; what usdface knows about
each language (its script, the way num2words reads its numbers, a sample
sentence) is data in ``data/languages.toml``. A language espeak-ng lists
that the table lacks still works, with defaults.

>>> language("EN").code
'en-us'
>>> language("fr").voice
'roa/fr'
>>> language("ar").rtl
True
"""

from __future__ import annotations

import os
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, replace
from functools import cache
from pathlib import Path
from typing import Any

from .errors import OptionError

DATA_FILE = Path(__file__).resolve().parent / "data" / "languages.toml"
DEFAULT_LANGUAGE = "en-us"

# ISO 15924 scripts written right to left.
RTL_SCRIPTS = frozenset({"Arab", "Hebr", "Syrc", "Thaa", "Nkoo", "Adlm"})
# Where espeak-ng's data folder lies when ESPEAK_DATA_PATH does not say (Debian's multiarch folder first).
_DATA_FOLDERS = (
    "/usr/lib/*/espeak-ng-data",
    "/usr/lib/espeak-ng-data",
    "/usr/share/espeak-ng-data",
    "/usr/local/share/espeak-ng-data",
    "/opt/homebrew/share/espeak-ng-data",
)


@dataclass(frozen=True)
class Language:
    """One language: its espeak-ng code and voice, its script and what usdface can do with it.

    ``left_out`` is the reason ``speak`` refuses the language (None: it speaks);
    ``sync_transcript`` and ``sync_audio`` say how a recording is synced with and
    without a transcript.
    """

    code: str
    name: str
    voice: str
    script: str = "Zzzz"
    rtl: bool = False
    num2words: str | None = None
    sample: str = ""
    english: bool = False
    left_out: str | None = None
    sync_transcript: str = ""
    sync_audio: str = ""

    @property
    def speaks(self) -> bool:
        """Whether ``usdface speak`` speaks this language."""
        return self.left_out is None


def is_english(code: str) -> bool:
    """Whether ``code`` (an espeak-ng code or voice identifier, any case) is an English one.

    >>> is_english("en-GB-scotland"), is_english("gmw/en-US+m3"), is_english("eo")
    (True, True, False)
    """
    bare = code.strip().lower().replace("_", "-").partition("+")[0].rpartition("/")[2]
    return bare == "en" or bare.startswith("en-")


@cache
def _table() -> dict[str, Any]:
    with DATA_FILE.open("rb") as handle:
        return tomllib.load(handle)


@dataclass(frozen=True)
class _Voice:
    identifier: str
    name: str
    codes: tuple[tuple[str, int], ...]  # (language code, priority), as the voice file lists them


def data_folder() -> Path | None:
    """The installed espeak-ng's data folder, or None when none is found."""
    override = os.environ.get("ESPEAK_DATA_PATH")
    candidates: list[Path] = [Path(override) / "espeak-ng-data", Path(override)] if override else []
    for pattern in _DATA_FOLDERS:
        candidates.extend(sorted(Path("/").glob(pattern.lstrip("/"))))
    for folder in candidates:
        if (folder / "lang").is_dir():
            return folder
    import shutil
    import subprocess

    program = shutil.which("espeak-ng")
    if program:
        try:
            found = subprocess.run([program, "--version"], capture_output=True, text=True, timeout=10, check=False)
        except (OSError, subprocess.SubprocessError):
            return None
        match = re.search(r"Data at:\s*(.+)$", found.stdout.strip())
        if match and (Path(match.group(1)) / "lang").is_dir():
            return Path(match.group(1))
    return None


def _read_voice(path: Path, identifier: str) -> _Voice | None:
    name, codes = identifier, []
    try:
        lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError:
        return None
    for line in lines:
        parts = line.partition("//")[0].split()
        if len(parts) >= 2 and parts[0] == "name":
            name = " ".join(parts[1:])
        elif len(parts) >= 2 and parts[0] == "language":
            priority = int(parts[2]) if len(parts) > 2 and parts[2].isdigit() else 5
            codes.append((parts[1], priority))
    return _Voice(identifier, name, tuple(codes)) if codes else None


@cache
def installed_voices() -> tuple[_Voice, ...]:
    """espeak-ng's language voices (not its variants), read from its voice files; () when it is not found."""
    folder = data_folder()
    if folder is None:
        return ()
    root = folder / "lang"
    voices = []
    for path in sorted(root.rglob("*")):
        if path.is_file():
            voice = _read_voice(path, path.relative_to(root).as_posix())
            if voice is not None:
                voices.append(voice)
    return tuple(voices)


def _entry(code: str, voice: str, name: str | None, installed: frozenset[str] = frozenset()) -> Language:
    row = _table()["language"].get(code, {})
    if row.get("preferred_voice") in installed:  # another voice speaks the language better (the row says why)
        voice = row["preferred_voice"]
    support = _table()["support"]["english" if is_english(code) else "other"]
    script = row.get("script", "Zzzz")
    return Language(
        code=code,
        name=row.get("name", name or code),
        voice=voice,
        script=script,
        rtl=row.get("rtl", script in RTL_SCRIPTS),
        num2words=row.get("num2words") or None,
        sample=row.get("sample", ""),
        english=is_english(code),
        left_out=row.get("left_out") or None,
        sync_transcript=row.get("sync_transcript", support["transcript"]),
        sync_audio=row.get("sync_audio", support["audio"]),
    )


@cache
def _registry() -> tuple[tuple[Language, ...], Mapping[str, Language]]:
    voices = installed_voices()
    primary: dict[str, _Voice] = {}
    for voice in voices:  # the first voice of a language is its voice, as espeak-ng lists them
        primary.setdefault(voice.codes[0][0], voice)
    if voices:
        installed = frozenset(voice.identifier for voice in voices)
        ordered = tuple(_entry(code, voice.identifier, voice.name, installed) for code, voice in sorted(primary.items()))
    else:  # no espeak-ng data folder here: the table's own voices
        ordered = tuple(_entry(code, row["voice"], None) for code, row in sorted(_table()["language"].items()))
    by_code = {entry.code: entry for entry in ordered}
    lookup: dict[str, Language] = {}
    for entry in ordered:
        lookup.setdefault(entry.code.lower(), entry)
    for entry in ordered:
        lookup.setdefault(entry.voice.lower(), entry)
    for code, voice in primary.items():  # the voice espeak-ng lists first, where the row prefers another
        lookup.setdefault(voice.identifier.lower(), by_code[code])
    for voice in voices:  # a further voice of a language (yue's Jyutping one) by its identifier
        code = voice.codes[0][0]
        if voice is not primary[code]:
            lookup.setdefault(voice.identifier.lower(), replace(by_code[code], voice=voice.identifier))
    # The other codes a language's voice file lists ("fr" for fr-fr): the best priority wins.
    aliases: dict[str, tuple[int, Language]] = {}
    for code, voice in primary.items():
        for alias, priority in voice.codes[1:]:
            if alias.lower() not in aliases or priority < aliases[alias.lower()][0]:
                aliases[alias.lower()] = (priority, by_code[code])
    for alias, (_, entry) in aliases.items():
        lookup.setdefault(alias, entry)
    for entry in ordered:
        lookup.setdefault(entry.voice.lower().rpartition("/")[2], entry)
        lookup.setdefault(entry.name.lower(), entry)
    if DEFAULT_LANGUAGE in lookup:  # plain "en" is usdface's default English
        lookup["en"] = lookup[DEFAULT_LANGUAGE]
    return ordered, lookup


def languages() -> tuple[Language, ...]:
    """Every language the installed espeak-ng lists, by code."""
    return _registry()[0]


def language(code: str = DEFAULT_LANGUAGE) -> Language:
    """The language ``code`` names: an espeak-ng code, voice identifier or name, any case, ``+variant`` ignored.

    Raises :class:`~usdface.errors.OptionError`, with the closest codes, for one espeak-ng lacks.
    """
    key = code.strip().lower().replace("_", "-").partition("+")[0]
    _, lookup = _registry()
    if key in lookup:
        return lookup[key]
    import difflib

    close = difflib.get_close_matches(key, list(lookup), n=4, cutoff=0.6)
    hint = f" (did you mean {', '.join(dict.fromkeys(lookup[c].code for c in close))}?)" if close else ""
    raise OptionError(f"espeak-ng has no language {code!r}{hint}; usdface languages lists them")
