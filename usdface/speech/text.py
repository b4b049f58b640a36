"""Text normalisation: what a speech engine and an aligner should read.

Numbers, currency, ordinals, years, dates, clock times, URLs, e-mail
addresses, abbreviations and symbols become words; typographic and accented
characters become plain ASCII; sentence punctuation (``. , ; : ? !``) stays
so synthesis keeps its pauses. Numbers too long to say as a value (over
:data:`MAX_SPOKEN_DIGITS` digits) are read digit by digit. The tables are in
``data/text.toml``.

Text is limited to :data:`MAX_TEXT_CHARS` characters and words to
:data:`MAX_WORD_LETTERS` letters; longer input is refused at once with
:class:`~usdface.errors.InputLimitError`.

>>> normalise("Dr. Smith paid $3.50 for 2 cafés at 10:30.")
'doctor Smith paid three dollars fifty cents for two cafes at ten thirty.'
>>> words("It's 1999, isn't it?")
["it's", 'nineteen', 'ninety', 'nine', "isn't", 'it']
>>> normalise("Mail bob@example.com or see https://usd.example.org/docs on 2026-12-16.")
'Mail bob at example dot com or see usd dot example dot org slash docs on december sixteenth twenty twenty six.'
>>> normalise("Call 99999999999999999999.")
'Call nine nine nine nine nine nine nine nine nine nine nine nine nine nine nine nine nine nine nine nine.'
"""

from __future__ import annotations

import logging
import re
import tomllib
import unicodedata
from functools import cache, partial
from pathlib import Path
from typing import Any

from ..errors import InputLimitError, TextError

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
_LETTER_THEN_DIGIT = re.compile(r"(?<=[A-Za-z])(?=\d)")
_DIGIT_THEN_LETTER = re.compile(r"(?<=\d)(?=[A-Za-z])")
_ISO_DATE = re.compile(r"\b(\d{4})-(0[1-9]|1[0-2])-(0[1-9]|[12]\d|3[01])\b")
_US_DATE = re.compile(r"\b(0?[1-9]|1[0-2])/(0?[1-9]|[12]\d|3[01])/(\d{4})\b")
_EMAIL = re.compile(r"\b([A-Za-z0-9._%+-]+)@([A-Za-z0-9-]+(?:\.[A-Za-z0-9-]+)+)\b")
_URL = re.compile(r"\b(?:https?://|www\.)[^\s<>\"']+", re.IGNORECASE)
_MONTHS = ("january", "february", "march", "april", "may", "june", "july", "august", "september", "october", "november", "december")

# Longest text normalise() accepts, in characters (about 13,000 words).
MAX_TEXT_CHARS = 80_000
# Longest word, in letters, after normalisation (the longest English dictionary words have 45).
MAX_WORD_LETTERS = 64
# Integers with more digits than this are read digit by digit.
MAX_SPOKEN_DIGITS = 15


@cache
def _tables() -> dict[str, Any]:
    with DATA_FILE.open("rb") as handle:
        return tomllib.load(handle)


def _number_words(number: float | int, **options: str) -> str:
    """``number`` in English words (num2words, imported only for text that has numbers)."""
    from num2words import num2words

    return num2words(number, lang="en", **options)


def _spell(number: float | int, **options: str) -> str:
    if isinstance(number, int) and len(str(abs(number))) > MAX_SPOKEN_DIGITS:
        return ("minus " if number < 0 else "") + _digits(str(abs(number)))
    return _number_words(number, **options).replace("-", " ").replace(",", "")


def _digits(text: str) -> str:
    """Each digit of ``text`` as a word: ``"42"`` is ``"four two"``."""
    return " ".join(_number_words(int(d)) for d in text if d.isdigit())


def _date(year: str, month: str, day: str) -> str:
    return f"{_MONTHS[int(month) - 1]} {_spell(int(day), to='ordinal')} {_spell(int(year), to='year')}"


def _address(text: str) -> str:
    """A host name or path read out: dots, slashes and other separators as words."""
    spoken = {".": " dot ", "/": " slash ", "-": " dash ", "_": " underscore ", ":": " colon ", "?": " question mark ",
              "=": " equals ", "&": " and ", "#": " hash ", "~": " tilde ", "%": " percent ", "+": " plus "}
    return "".join(spoken.get(char, char) for char in text.rstrip("/."))


def _url(match: re.Match[str]) -> str:
    url = match.group(0)
    trailing = ""
    while url and url[-1] in ".,;:?!)":
        trailing, url = url[-1] + trailing, url[:-1]
    url = re.sub(r"^(https?://)", "", url, flags=re.IGNORECASE)
    return _address(url) + trailing


def _currency(match: re.Match[str]) -> str:
    unit, units, sub, subs = _tables()["currency"][match.group(1)]
    whole_text, fraction = match.group(2).replace(",", ""), match.group(3)
    if len(whole_text) > MAX_SPOKEN_DIGITS:
        return f"{_digits(whole_text)} {units}" + (f" point {_digits(fraction)}" if fraction else "")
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


def _abbreviation(spoken: str, match: re.Match[str]) -> str:
    """An abbreviation's ``spoken`` form; one that ends the text keeps its full stop as the sentence's."""
    return spoken + ("." if match.group(1) is not None else "")


def _number(match: re.Match[str]) -> str:
    sign, whole, fraction = match.group(1), match.group(2).replace(",", ""), match.group(3)
    spoken = _digits(whole) if len(whole) > MAX_SPOKEN_DIGITS else _spell(int(whole))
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
    check_length(text)
    result = _normalise_plain(MARK_PATTERN.sub(" ", text))
    if not _WORD.search(result.lower()):
        shown = text if len(text) <= 60 else text[:57] + "..."
        raise TextError(f"nothing to pronounce in the text {shown!r}")
    if len(result) > 2 * MAX_TEXT_CHARS:
        raise InputLimitError(
            f"the text reads as {len(result):,} characters once numbers and symbols are spelt out; "
            f"usdface reads at most {2 * MAX_TEXT_CHARS:,}: split it into several lines"
        )
    longest = max(re.findall(r"[A-Za-z]+", result), key=len)
    if len(longest) > MAX_WORD_LETTERS:
        raise InputLimitError(
            f"the word {longest[:24]}... has {len(longest):,} letters; words are limited to {MAX_WORD_LETTERS} letters"
        )
    return result


def check_length(text: str) -> None:
    """Refuse text over :data:`MAX_TEXT_CHARS` characters, before any work on it."""
    if len(text) > MAX_TEXT_CHARS:
        raise InputLimitError(
            f"the text has {len(text):,} characters; usdface reads at most {MAX_TEXT_CHARS:,} "
            "(about 13,000 words): split it into several lines"
        )


def normalise_keeping_marks(text: str) -> str:
    """Like :func:`normalise`, but SSML ``<mark name="..."/>`` tags stay in place.

    >>> normalise_keeping_marks('Hi <mark name="m1"/> 2 you')
    'Hi <mark name="m1"/> two you'
    """
    check_length(text)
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
    text = _URL.sub(_url, text)
    text = _EMAIL.sub(lambda m: f"{_address(m.group(1))} at {_address(m.group(2))}", text)
    text = _ISO_DATE.sub(lambda m: _date(m.group(1), m.group(2), m.group(3)), text)
    text = _US_DATE.sub(lambda m: _date(m.group(3), m.group(1), m.group(2)), text)
    text = re.sub(rf"([{currency_signs}])\s?(\d[\d,]*)(\.\d+)?", lambda m: f" {_currency(m)} ", text)
    for symbol, spoken in tables["symbols"].items():
        text = text.replace(symbol, f" {spoken} ")
    for abbreviation, spoken in tables["abbreviations"].items():
        text = re.sub(rf"(?<![\w.]){re.escape(abbreviation)}(\s*$)?", partial(_abbreviation, spoken), text, flags=re.IGNORECASE)
    text = _LETTER_THEN_DIGIT.sub(" ", text)
    text = _ORDINAL.sub(lambda m: _spell(int(m.group(1)), to="ordinal") if len(m.group(1)) <= MAX_SPOKEN_DIGITS else _digits(m.group(1)) + " " + m.group(2), text)
    text = _DECADE.sub(_decade, text)
    text = _CLOCK.sub(_clock, text)
    text = _YEAR.sub(lambda m: _spell(int(m.group(1)), to="year"), text)
    text = _DOTTED.sub(lambda m: " point ".join(m.group(0).split(".")), text)
    text = _DIGIT_THEN_LETTER.sub(" ", text)
    text = re.sub(r"(?<![\w.])\.(\d+)", lambda m: f"point {_digits(m.group(1))}", text)
    text = _NUMBER.sub(_number, text)
    text = re.sub(r"\d+", lambda m: f" {_digits(m.group(0))} ", text)  # digits no rule read, one by one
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


def word_spans(normalised: str) -> list[tuple[int, int, str]]:
    """(start, end, lower-case word) of each word of already normalised text; SSML marks are not words.

    >>> word_spans('of the <mark name="m1"/> moon')
    [(0, 2, 'of'), (3, 6, 'the'), (25, 29, 'moon')]
    """
    marks = [match.span() for match in MARK_PATTERN.finditer(normalised)]
    return [
        (match.start(), match.end(), match.group())
        for match in _WORD.finditer(normalised.lower())
        if not any(start <= match.start() < end for start, end in marks)
    ]
