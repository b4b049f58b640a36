"""A pronunciation lexicon: how invented and proper names are said, in place of the dictionary's and the G2P's guess.

A lexicon file has CMU dictionary lines, ``WORD  PH ON EMES``: in English
ARPAbet phonemes of the inventory (:mod:`usdface.phonemes`; a stress digit
on a vowel is kept as its stress), in any other language IPA phones
(:mod:`usdface.ipa`), separated by spaces or written as one string that
the inventory splits. ``;;;`` starts a comment line, ``#`` a comment after
an entry, and ``WORD(2)`` adds another pronunciation of ``WORD``. Words
are keyed as the transcript reads them: upper case in English, casefolded
in other languages.

>>> parse_pronunciation("z ih1 k s th ao0 r", "en-us")
('Z', 'IH1', 'K', 'S', 'TH', 'AO0', 'R')
>>> parse_pronunciation("ʁɔ̃", "fr"), parse_pronunciation("ʁ ɔ̃", "fr")
(('ʁ', 'ɔ̃'), ('ʁ', 'ɔ̃'))
>>> lexicon = parse_lexicon(";;; names\\nZYXTHOR  Z IH1 K S TH AO0 R\\nZYXTHOR(2)  Z AY1 K S TH AO0 R  # also\\n")
>>> lexicon.lookup("Zyxthor")
(('Z', 'IH1', 'K', 'S', 'TH', 'AO0', 'R'), ('Z', 'AY1', 'K', 'S', 'TH', 'AO0', 'R'))
>>> print(lexicon.text(["zyxthor", "hello"]), end="")
ZYXTHOR  Z IH1 K S TH AO0 R
ZYXTHOR(2)  Z AY1 K S TH AO0 R
>>> aligner_phones(("Y", "UW1", "AX0", "YU1"))
('Y', 'UW', 'AH', 'Y', 'UW')
"""

from __future__ import annotations

import os
import re
import tomllib
import unicodedata
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

from .. import ipa
from .. import phonemes as inventory
from ..errors import InputFileError, PhonemeError
from ..fileio import atomic_write_text
from ..languages import DEFAULT_LANGUAGE, is_english

DATA_FILE = Path(__file__).resolve().parent / "data" / "lexicon.toml"

Pronunciation = tuple[str, ...]
_ALTERNATE = re.compile(r"^(?P<word>.+?)\((?P<number>\d+)\)$")
_HEADING = re.compile(r";;; usdface pronunciation lexicon \((?P<kind>ARPAbet|IPA), ?(?P<language>[^)]*)\)")


@cache
def data() -> dict[str, Any]:
    """The lexicon tables (``data/lexicon.toml``): aligner spellings and espeak-ng mnemonics."""
    with DATA_FILE.open("rb") as handle:
        return tomllib.load(handle)


def entry_word(word: str, language: str = DEFAULT_LANGUAGE) -> str:
    """``word`` as a lexicon keys it: upper case in English, casefolded otherwise.

    >>> entry_word("Zyxthor"), entry_word("Élodie", "fr")
    ('ZYXTHOR', 'élodie')
    """
    normal = unicodedata.normalize("NFC", word.strip())
    return normal.upper() if is_english(language) else normal.casefold()


@dataclass(frozen=True)
class Lexicon:
    """Pronunciations by word (keyed by :func:`entry_word`), in ``language``: ARPAbet in English, IPA otherwise."""

    language: str = DEFAULT_LANGUAGE
    entries: Mapping[str, tuple[Pronunciation, ...]] = field(default_factory=dict)

    @property
    def english(self) -> bool:
        """Whether its pronunciations are ARPAbet (an English lexicon)."""
        return is_english(self.language)

    def lookup(self, word: str) -> tuple[Pronunciation, ...]:
        """Every pronunciation of ``word`` (any case), first the preferred; empty when absent."""
        return tuple(self.entries.get(entry_word(word, self.language), ()))

    def __contains__(self, word: object) -> bool:
        return isinstance(word, str) and bool(self.lookup(word))

    def __len__(self) -> int:
        return len(self.entries)

    def text(self, words: Iterable[str] | None = None) -> str:
        """CMU dictionary lines of the entries of ``words`` (all when None), in entry order: what a shot records."""
        wanted = None if words is None else {entry_word(w, self.language) for w in words}
        lines: list[str] = []
        for word, pronunciations in self.entries.items():
            if wanted is None or word in wanted:
                lines.extend(_line(word, number, p) for number, p in enumerate(pronunciations, 1))
        return "".join(f"{line}\n" for line in lines)


def _line(word: str, number: int, pronunciation: Pronunciation) -> str:
    return f"{word if number == 1 else f'{word}({number})'}  {' '.join(pronunciation)}"


def parse_pronunciation(text: str, language: str = DEFAULT_LANGUAGE) -> Pronunciation:
    """The phones of one pronunciation: ARPAbet (stress digits kept) in English, IPA otherwise.

    A :class:`PhonemeError` names a phone the inventory lacks.
    """
    if not text.strip():
        raise PhonemeError("the pronunciation has no phones")
    if is_english(language):
        return tuple(_arpabet(token) for token in text.split())
    tokens = text.split()
    if len(tokens) == 1:
        return _split_ipa(tokens[0])
    return tuple(_ipa_phone(token) for token in tokens)


def _arpabet(token: str) -> str:
    name = token.upper()
    base, digit = (name[:-1], name[-1]) if name[-1:].isdigit() else (name, "")
    if base not in inventory.inventory():
        raise PhonemeError(f"unknown ARPAbet phoneme {token!r}; expected one of {', '.join(inventory.inventory())}")
    if digit and (not inventory.is_vowel(base) or digit not in "012"):
        raise PhonemeError(f"{token!r}: only a vowel takes a stress digit, and only 0, 1 or 2")
    return name


def _ipa_phone(token: str) -> str:
    phone = ipa.normalise(token)
    ipa.features(phone)  # a PhonemeError names an unknown letter
    if not ipa.is_ipa_phone(phone):
        raise PhonemeError(f"{token!r} is not an IPA phone")
    return phone


def _split_ipa(text: str) -> Pronunciation:
    """One IPA string as phones: each letter starts a phone; diacritics, modifiers, length and a tie bar join it."""
    phones: list[str] = []
    tied = False
    for char in unicodedata.normalize("NFC", text):
        if _is_letter(char) and phones and not tied:
            phones.append(char)
        elif phones:
            phones[-1] += char
        else:
            phones.append(char)
        tied = char in "͜͡"
    return tuple(_ipa_phone(phone) for phone in phones)


def _is_letter(char: str) -> bool:
    try:
        ipa.features(char)
    except PhonemeError as error:
        if "has no IPA letter" in str(error):
            return False
        raise
    return True


def parse_lexicon(text: str, language: str = DEFAULT_LANGUAGE, source: str = "the lexicon") -> Lexicon:
    """A lexicon from the text of a lexicon file; errors name ``source`` and the line.

    A file whose heading (written by :func:`add_entry`) gives another kind
    of phones than ``language`` takes is an :class:`InputFileError`.
    """
    entries: dict[str, dict[int, Pronunciation]] = {}
    for number, line in enumerate(text.splitlines(), 1):
        heading = _HEADING.fullmatch(line.strip())
        if heading and (heading["kind"] == "ARPAbet") != is_english(language):
            wanted = "English, without --language" if heading["kind"] == "ARPAbet" else f"its language, {heading['language']}"
            raise InputFileError(f"{source}:{number}: this lexicon holds {heading['kind']} phones; read it in {wanted}")
        parsed = _parse_line(line, language, f"{source}:{number}")
        if parsed is not None:
            word, alternate, pronunciation = parsed
            entries.setdefault(word, {})[alternate] = pronunciation
    return Lexicon(language, {word: tuple(p for _, p in sorted(numbered.items())) for word, numbered in entries.items()})


def _parse_line(line: str, language: str, where: str) -> tuple[str, int, Pronunciation] | None:
    """(word, alternate number, pronunciation) of one line; None for a blank or comment line."""
    content = line.split("#", 1)[0].strip()
    if not content or content.startswith(";;;"):
        return None
    head, _, rest = content.replace("\t", " ").partition(" ")
    if not rest.strip():
        raise InputFileError(f"{where}: {head!r} has no pronunciation (write WORD, two spaces, then its phones)")
    alternate = 1
    found = _ALTERNATE.match(head)
    if found:
        head, alternate = found["word"], int(found["number"])
        if alternate < 1:
            raise InputFileError(f"{where}: an alternate pronunciation is numbered from 2, as {head}(2)")
    if not _one_word(head, language):
        raise InputFileError(f"{where}: {head!r} is not one word as a transcript reads it (letters and apostrophes)")
    try:
        pronunciation = parse_pronunciation(rest, language)
    except PhonemeError as exc:
        raise PhonemeError(f"{where}: {exc}") from None
    return entry_word(head, language), alternate, pronunciation


def _one_word(word: str, language: str) -> bool:
    """Whether the transcript reader reads ``word`` as exactly that one word."""
    from ..errors import UsdFaceError
    from .text import words

    try:
        read = words(word, language)
    except UsdFaceError:
        return False
    return len(read) == 1 and entry_word(read[0], language) == entry_word(word, language)


def read_lexicon(path: str | os.PathLike[str], language: str = DEFAULT_LANGUAGE) -> Lexicon:
    """The lexicon in the file at ``path`` (an :class:`InputFileError` when missing, unreadable or bad)."""
    file = Path(path)
    return parse_lexicon(_read_text(file), language, str(file))


def _read_text(file: Path) -> str:
    """The text of a lexicon file (UTF-8, a byte-order mark allowed); an :class:`InputFileError` when missing or unreadable."""
    try:
        return file.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise InputFileError(f"no lexicon file {file}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputFileError(f"cannot read the lexicon {file}: {exc}") from None


def add_entry(path: str | os.PathLike[str], word: str, phonemes: str | Iterable[str], language: str = DEFAULT_LANGUAGE) -> Lexicon:
    """Say ``word`` as ``phonemes`` (a pronunciation's text or its phones) in the lexicon file at ``path`` (created when absent); the lexicon written.

    The word's earlier lines (alternates too) give way to the new one, which
    takes the place of the first; comments and other lines stay as they
    were. The file is replaced atomically.
    """
    file = Path(path)
    text = _read_text(file) if file.exists() else ""
    parse_lexicon(text, language, str(file))  # refuse to rewrite a file that does not read
    pronunciation = parse_pronunciation(phonemes if isinstance(phonemes, str) else " ".join(phonemes), language)
    if not _one_word(word, language):
        raise InputFileError(f"{word!r} is not one word as a transcript reads it (letters and apostrophes)")
    key = entry_word(word, language)
    new = _line(key, 1, pronunciation)
    kept: list[str] = []
    placed = False
    for line in text.splitlines():
        parsed = _parse_line(line, language, str(file))
        if parsed is not None and parsed[0] == key:
            if not placed:
                kept.append(new)
                placed = True
            continue
        kept.append(line)
    if not placed:
        if not kept:
            kept.append(f";;; usdface pronunciation lexicon ({'ARPAbet' if is_english(language) else 'IPA'}, {language})")
        kept.append(new)
    result = "".join(f"{line}\n" for line in kept)
    atomic_write_text(file, result)
    return parse_lexicon(result, language, str(file))


def aligner_phones(pronunciation: Pronunciation) -> Pronunciation:
    """An English pronunciation as pocketsphinx phones: no stress digits, AX and YU spelt as the model's phones."""
    spelt = data()["aligner"]
    return tuple(p for phone in pronunciation for p in spelt.get(_base(phone), [_base(phone)]))


def stresses(pronunciation: Pronunciation) -> tuple[tuple[str, int], ...]:
    """An English pronunciation as (phoneme, stress): a vowel's digit, else the default (:func:`usdface.phonemes.default_stress`)."""
    return tuple((_base(p), int(p[-1]) if p[-1:].isdigit() else inventory.default_stress(_base(p))) for p in pronunciation)


def _base(phone: str) -> str:
    return phone.rstrip("012")

