"""Text normalisation: what a speech engine and an aligner should read.

Numbers, currency, ordinals, years, clock times, abbreviations and symbols
become words; typographic and accented characters become plain ASCII;
sentence punctuation (``. , ; : ? !``) stays so synthesis keeps its pauses.
The tables are in ``data/text.toml``.

>>> normalise("Dr. Smith paid $3.50 for 2 cafés at 10:30.")
'doctor Smith paid three dollars fifty cents for two cafes at ten thirty.'
>>> words("It's 1999, isn't it?")
["it's", 'nineteen', 'ninety', 'nine', "isn't", 'it']
"""

from __future__ import annotations

import logging
import re
import tomllib
import unicodedata
from functools import cache
from pathlib import Path
from typing import Any

from num2words import num2words

from ..errors import TextError

log = logging.getLogger(__name__)

DATA_FILE = Path(__file__).resolve().parent / "data" / "text.toml"

MARK_PATTERN = re.compile(r"<mark\s+name\s*=\s*\"([^\"<>]*)\"\s*/>", re.IGNORECASE)
_WORD = re.compile(r"[a-z]+(?:'[a-z]+)*")
_NUMBER = re.compile(r"(?<![\w.])(-)?(\d{1,3}(?:,\d{3})+|\d+)(\.\d+)?(?![\d])")
_ORDINAL = re.compile(r"\b(\d+)(st|nd|rd|th)\b", re.IGNORECASE)
_DECADE = re.compile(r"\b(\d{1,3})0'?s\b")
_DOTTED = re.compile(r"\b\d+(?:\.\d+){2,}\b")
_CLOCK = re.compile(r"\b([01]?\d|2[0-3]):([0-5]\d)\b")
_YEAR = re.compile(r"(?<![\d,.$€£¥-])\b(1[1-9]\d\d|20\d\d)\b(?!\d|,\d|\.\d)")
_KEPT_PUNCTUATION = ".,;:?!'"


@cache
def _tables() -> dict[str, Any]:
    with DATA_FILE.open("rb") as handle:
        return tomllib.load(handle)


def _spell(number: float | int, **options: str) -> str:
    return num2words(number, lang="en", **options).replace("-", " ").replace(",", "")


def _currency(match: re.Match[str]) -> str:
    unit, units, sub, subs = _tables()["currency"][match.group(1)]
    whole_text, fraction = match.group(2).replace(",", ""), match.group(3)
    whole = int(whole_text)
    cents = int(round(float("0" + fraction) * 100)) if fraction else 0
    parts = []
    if whole or not cents:
        parts.append(f"{_spell(whole)} {unit if whole == 1 else units}")
    if cents:
        parts.append(f"{_spell(cents)} {sub if cents == 1 else subs}")
    return " ".join(parts)


def _decade(match: re.Match[str]) -> str:
    decade = int(match.group(1) + "0")
    spoken = _spell(decade, to="year") if len(match.group(1)) == 3 else _spell(decade)
    last = spoken.rsplit(" ", 1)
    tail = last[-1][:-1] + "ies" if last[-1].endswith("y") else last[-1] + "s"
    return " ".join([*last[:-1], tail])


def _clock(match: re.Match[str]) -> str:
    hours, minutes = int(match.group(1)), int(match.group(2))
    if minutes == 0:
        return f"{_spell(hours)} o'clock"
    return f"{_spell(hours)} {'oh ' if minutes < 10 else ''}{_spell(minutes)}"


def _number(match: re.Match[str]) -> str:
    sign, whole, fraction = match.group(1), match.group(2).replace(",", ""), match.group(3)
    spoken = _spell(int(whole))
    if fraction:
        spoken += " point " + " ".join(_spell(int(d)) for d in fraction[1:])
    return f"minus {spoken}" if sign else spoken


def _ascii(text: str) -> str:
    """Accented letters lose their accents; other non-ASCII characters go."""
    out = []
    for char in unicodedata.normalize("NFKD", text):
        if ord(char) < 128:
            out.append(char)
        elif unicodedata.category(char) == "Mn":
            continue
        elif unicodedata.category(char).startswith("Z"):
            out.append(" ")
        else:
            log.info("dropping character %r (U+%04X) from text", char, ord(char))
            out.append(" ")
    return "".join(out)


def normalise(text: str) -> str:
    """``text`` as plain words for a speech engine (see the module docstring).

    SSML ``<mark/>`` tags are removed; use :func:`normalise_keeping_marks`
    to keep them. Raises :class:`~usdface.errors.TextError` when nothing
    pronounceable is left.
    """
    result = _normalise_plain(MARK_PATTERN.sub(" ", text))
    if not _WORD.search(result.lower()):
        shown = text if len(text) <= 60 else text[:57] + "..."
        raise TextError(f"nothing to pronounce in the text {shown!r}")
    return result


def normalise_keeping_marks(text: str) -> str:
    """Like :func:`normalise`, but SSML ``<mark name="..."/>`` tags stay in place.

    >>> normalise_keeping_marks('Hi <mark name="m1"/> 2 you')
    'Hi <mark name="m1"/> two you'
    """
    pieces = MARK_PATTERN.split(text)
    out = []
    for index, piece in enumerate(pieces):
        if index % 2:
            out.append(f'<mark name="{piece}"/>')
        elif piece.strip():
            out.append(_normalise_plain(piece))
    result = " ".join(out)
    normalise(MARK_PATTERN.sub(" ", result))  # raises when nothing is pronounceable
    return result


def _normalise_plain(text: str) -> str:
    tables = _tables()
    text = unicodedata.normalize("NFKC", text)
    for old, new in tables["typography"].items():
        text = text.replace(old, new)
    currency_signs = "".join(re.escape(sign) for sign in tables["currency"])
    text = re.sub(rf"([{currency_signs}])\s?(\d[\d,]*)(\.\d+)?", _currency, text)
    for symbol, spoken in tables["symbols"].items():
        text = text.replace(symbol, f" {spoken} ")
    for abbreviation, spoken in tables["abbreviations"].items():
        # An abbreviation that ends the text keeps its full stop as the sentence's.
        text = re.sub(rf"(?<![\w.]){re.escape(abbreviation)}(\s*$)?", lambda m, s=spoken: s + ("." if m.group(1) is not None else ""),
                      text, flags=re.IGNORECASE)
    text = _ORDINAL.sub(lambda m: _spell(int(m.group(1)), to="ordinal"), text)
    text = _DECADE.sub(_decade, text)
    text = _CLOCK.sub(_clock, text)
    text = _YEAR.sub(lambda m: _spell(int(m.group(1)), to="year"), text)
    text = _DOTTED.sub(lambda m: " point ".join(m.group(0).split(".")), text)
    text = _NUMBER.sub(_number, text)
    text = _ascii(text)
    text = re.sub(r"(?<=[A-Za-z])-(?=[A-Za-z])", " ", text)
    text = "".join(c if c.isalnum() or c in _KEPT_PUNCTUATION or c.isspace() else " " for c in text)
    text = re.sub(r"(?<![A-Za-z])'|'(?![A-Za-z])", " ", text)
    text = re.sub(r"\s+([.,;:?!])", r"\1", text)
    text = re.sub(r"([.,;:?!])(?=[^\s.,;:?!])", r"\1 ", text)
    return re.sub(r"\s+", " ", text).strip()


def words(text: str) -> list[str]:
    """The words of ``text`` after normalisation, lower case, in order."""
    return _WORD.findall(normalise(text).lower())
