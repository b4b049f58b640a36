"""Text normalisation: what a speech engine and an aligner should read.

Numbers, currency, ordinals, years, dates, clock times, URLs, e-mail
addresses, abbreviations and symbols become words; typographic and accented
characters become plain ASCII; sentence punctuation (``. , ; : ? !``) stays
so synthesis keeps its pauses. Numbers too long to say as a value (over
:data:`MAX_SPOKEN_DIGITS` digits) are read digit by digit. The tables are in
``data/text.toml``.

Every function takes the text's ``language`` (an espeak-ng code, see
:mod:`usdface.languages`; English, the default, is ``en-us``). What the
paragraph above says is English's normalisation. Any other language keeps its
script: letters of every script and their combining marks stay, in Unicode
NFC (right-to-left text in its logical order), with no folding to ASCII;
full-width forms become their plain ones and each script's sentence marks
(``。 ، ؟ । ။`` ...) the plain ``. , ; : ? !``; other symbols go. Whole
numbers are read by num2words in the language where num2words knows it
(:attr:`usdface.languages.Language.num2words`); numbers with a decimal or
group separator, and every number of a language num2words lacks, stay as
digits for espeak-ng, which reads them by the language's own conventions.
Words are what spaces and punctuation separate, except that each Han
character and each kana (with the small kana, ``ー`` and the iteration marks
that follow it) is a word of its own; a run of Thai, Lao, Khmer or Myanmar
letters, which have no spaces between words, stays one word, and espeak-ng
segments it as it speaks.

Text is limited to :data:`MAX_TEXT_CHARS` characters and words to
:data:`MAX_WORD_LETTERS` letters (a run of Thai, Lao, Khmer or Myanmar to
:data:`MAX_UNSPACED_LETTERS`); longer input is refused at once with
:class:`~usdface.errors.InputLimitError`.

>>> normalise("Dr. Smith paid $3.50 for 2 cafés at 10:30.")
'doctor Smith paid three dollars fifty cents for two cafes at ten thirty.'
>>> words("It's 1999, isn't it?")
["it's", 'nineteen', 'ninety', 'nine', "isn't", 'it']
>>> normalise("Mail bob@example.com or see https://usd.example.org/docs on 2026-12-16.")
'Mail bob at example dot com or see usd dot example dot org slash docs on december sixteenth twenty twenty six.'
>>> normalise("Call 99999999999999999999.")
'Call nine nine nine nine nine nine nine nine nine nine nine nine nine nine nine nine nine nine nine nine.'
>>> normalise("Ma mère a 42 ans, et 3,5 chats.", language="fr")
'Ma mère a quarante deux ans, et 3,5 chats.'
>>> words("我爱妈妈。", language="cmn")
['我', '爱', '妈', '妈']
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
from ..languages import DEFAULT_LANGUAGE, is_english
from ..languages import language as _language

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
# Longest run of letters in a script written without spaces between words (Thai, Lao, Khmer, Myanmar).
MAX_UNSPACED_LETTERS = 256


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


def normalise(text: str, language: str = DEFAULT_LANGUAGE) -> str:
    """``text`` as plain words for a speech engine (see the module docstring).

    SSML ``<mark/>`` tags are removed; use :func:`normalise_keeping_marks`
    to keep them. Raises :class:`~usdface.errors.TextError` when nothing
    pronounceable is left, :class:`~usdface.errors.OptionError` for a
    language espeak-ng lacks.
    """
    check_length(text)
    if not is_english(language):
        return _normalise_other(MARK_PATTERN.sub(" ", text), language, text)
    result = _normalise_plain(MARK_PATTERN.sub(" ", text))
    if not _WORD.search(result.lower()):
        shown = text if len(text) <= 60 else text[:57] + "..."
        raise TextError(f"nothing to pronounce in the text {shown!r}")
    _check_spelt_length(result)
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


def normalise_keeping_marks(text: str, language: str = DEFAULT_LANGUAGE) -> str:
    """Like :func:`normalise`, but SSML ``<mark name="..."/>`` tags stay in place.

    >>> normalise_keeping_marks('Hi <mark name="m1"/> 2 you')
    'Hi <mark name="m1"/> two you'
    """
    check_length(text)
    english = is_english(language)
    pieces = MARK_PATTERN.split(text)
    out = []
    for index, piece in enumerate(pieces):
        if index % 2:
            out.append(f'<mark name="{piece}"/>')
        elif piece.strip():
            out.append(_normalise_plain(piece) if english else _normalise_other(piece, language, text, check=False))
    result = " ".join(out)
    if english:
        normalise(MARK_PATTERN.sub(" ", result))  # raises when nothing is pronounceable
    else:
        _check_other(MARK_PATTERN.sub(" ", result), text)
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


def words(text: str, language: str = DEFAULT_LANGUAGE) -> list[str]:
    """The words of ``text`` after normalisation, lower case, in order."""
    if not is_english(language):
        return [word for _, _, word in word_spans(normalise(text, language), language)]
    return _WORD.findall(normalise(text).lower())


def word_spans(normalised: str, language: str = DEFAULT_LANGUAGE) -> list[tuple[int, int, str]]:
    """(start, end, lower-case word) of each word of already normalised text; SSML marks are not words.

    >>> word_spans('of the <mark name="m1"/> moon')
    [(0, 2, 'of'), (3, 6, 'the'), (25, 29, 'moon')]
    >>> word_spans("Привет, мама!", language="ru")
    [(0, 6, 'привет'), (8, 12, 'мама')]
    """
    marks = [match.span() for match in MARK_PATTERN.finditer(normalised)]
    if not is_english(language):
        return [
            (start, end, normalised[start:end].lower())
            for start, end in _script_word_spans(normalised)
            if not any(low <= start < high for low, high in marks)
        ]
    return [
        (match.start(), match.end(), match.group())
        for match in _WORD.finditer(normalised.lower())
        if not any(start <= match.start() < end for start, end in marks)
    ]


# --- Languages other than English -------------------------------------------------------------

# Each script's sentence and clause marks, as the plain ones synthesis pauses at; quotes and brackets go.
_SCRIPT_PUNCTUATION = str.maketrans({
    "。": ".", "、": ",", "・": " ", "「": " ", "」": " ", "『": " ", "』": " ", "【": " ", "】": " ", "〈": " ", "〉": " ",
    "《": " ", "》": " ", "〔": " ", "〕": " ", "«": " ", "»": " ", "„": " ", "‚": " ", "‹": " ", "›": " ", "¿": " ", "¡": " ",
    "،": ",", "؛": ";", "؟": "?", "۔": ".", "।": ".", "॥": ".", "։": ".", "՝": ",", "።": ".", "፣": ",", "፤": ";", "፧": "?",
    "၊": ",", "။": ".", "។": ".", "៕": ".", "׃": ":", "჻": ".", "꓾": ",", "꓿": ".",
})
# Characters that join the letters either side of them into one word.
_JOINERS = frozenset("'-·׳״\u200c\u200d")
_SEPARATORS = ".,\u066b\u066c"  # decimal and group separators (ASCII, Arabic)
_INTEGER = re.compile(rf"(?<!\d[{_SEPARATORS}])(?<!\w)(-)?(\d+)(?![{_SEPARATORS}]?\d)")
# Kana that belong to the kana before them: small kana, the long-vowel mark, iteration and sound marks.
_KANA_FOLLOWERS = frozenset("ぁぃぅぇぉっゃゅょゎゕゖァィゥェォッャュョヮヵヶㇰㇱㇲㇳㇴㇵㇶㇷㇸㇹㇺㇻㇼㇽㇾㇿーゝゞヽヾ々゛゜\u3099\u309a")


def _is_ideographic(char: str) -> bool:
    """Han and kana: each is a word of its own."""
    point = ord(char)
    return (0x3040 <= point <= 0x30FF or 0x3100 <= point <= 0x312F or 0x31F0 <= point <= 0x31FF
            or 0x3400 <= point <= 0x4DBF or 0x4E00 <= point <= 0x9FFF or 0xF900 <= point <= 0xFAFF
            or 0x20000 <= point <= 0x3FFFF)


def _is_unspaced(char: str) -> bool:
    """Thai, Lao, Myanmar and Khmer: scripts written without spaces between words."""
    point = ord(char)
    return 0x0E00 <= point <= 0x0EFF or 0x1000 <= point <= 0x109F or 0x1780 <= point <= 0x17FF or 0x19E0 <= point <= 0x19FF


def _is_word_char(char: str) -> bool:
    category = unicodedata.category(char)
    return category[0] in "LM" or category == "Nd"


def _script_word_spans(text: str) -> list[tuple[int, int]]:
    """(start, end) of each word of ``text`` in any script (see the module docstring)."""
    spans: list[tuple[int, int]] = []
    start: int | None = None
    for index, char in enumerate(text):
        if _is_word_char(char):
            if start is not None and (_is_ideographic(char) and char not in _KANA_FOLLOWERS or _is_ideographic(text[index - 1])
                                      and not (char in _KANA_FOLLOWERS or unicodedata.category(char)[0] == "M")):
                spans.append((start, index))
                start = None
            if start is None:
                start = index
        elif char in _JOINERS and start is not None and index + 1 < len(text) and _is_word_char(text[index + 1]):
            continue
        elif start is not None:
            spans.append((start, index))
            start = None
    if start is not None:
        spans.append((start, len(text)))
    return spans


def _spell_in(number: int, code: str | None) -> str | None:
    """``number`` in words of the num2words language ``code``; None where num2words cannot say it."""
    if code is None:
        return None
    from num2words import num2words

    try:
        spoken = num2words(number, lang=code)
    except Exception as exc:  # num2words raises many kinds for what a language cannot say
        log.debug("num2words (%s) cannot read %d: %s", code, number, exc)
        return None
    return re.sub(r"\s+", " ", spoken.replace("-", " ").replace(",", " ")).strip()


def _other_integer(code: str | None, match: re.Match[str]) -> str:
    sign, digits = match.group(1), match.group(2)
    if len(digits) > MAX_SPOKEN_DIGITS:
        spoken = [_spell_in(int(d), code) for d in digits]
        return " ".join(spoken) if all(spoken) else match.group(0)  # type: ignore[arg-type]
    value = int(digits)
    spoken_value = _spell_in(-value if sign else value, code)
    return spoken_value if spoken_value is not None else match.group(0)


def _normalise_other(text: str, language: str, given: str, check: bool = True) -> str:
    """``text`` normalised for espeak-ng in ``language`` (not English), keeping its script."""
    entry = _language(language)
    text = "".join(unicodedata.normalize("NFKC", c) if 0xFF00 <= ord(c) <= 0xFFEF else c for c in text)
    text = unicodedata.normalize("NFC", text)
    for old, new in _tables()["typography"].items():
        text = text.replace(old, new)
    text = text.translate(_SCRIPT_PUNCTUATION)
    out = []
    for index, char in enumerate(text):
        if _is_word_char(char) or char in _KEPT_PUNCTUATION or char.isspace() or char == "-" or char in _SEPARATORS:
            out.append(char)
        elif char in _JOINERS and 0 < index < len(text) - 1 and _is_word_char(text[index - 1]) and _is_word_char(text[index + 1]):
            out.append(char)
        else:
            if unicodedata.category(char)[0] not in "PZC":
                log.info("dropping character %r (U+%04X) from text", char, ord(char))
            out.append(" ")
    text = "".join(out)
    # A hyphen or apostrophe is kept only inside a word (Maltese d-dar, French j'ai); a minus sign before a number.
    text = re.sub(r"(?<![^\W_])-(?!\d)|(?<=[^\W_])-(?![^\W_])|(?<=\d)-", " ", text)
    text = re.sub(r"(?<![^\W_])'|'(?![^\W_])", " ", text)
    text = re.sub(r"(?<!\d)[\u066b\u066c]|[\u066b\u066c](?!\d)", " ", text)
    if check:
        _check_words(text)
    text = _INTEGER.sub(partial(_other_integer, entry.num2words), re.sub(r"\s+", " ", text))
    text = re.sub(r"\s+([.,;:?!])", r"\1", text)
    text = re.sub(r"([.,;:?!])(?=[^\s\d.,;:?!])|(?<=\D)([.,;:?!])(?=\d)", r"\1\2 ", text)
    result = re.sub(r"\s+", " ", text).strip()
    if check:
        _check_other(result, given)
    return result


def _check_words(text: str) -> None:
    """Refuse a word over :data:`MAX_WORD_LETTERS` letters (a run of an unspaced script over :data:`MAX_UNSPACED_LETTERS`)."""
    for start, end in _script_word_spans(text):
        word = text[start:end]
        limit = MAX_UNSPACED_LETTERS if _is_unspaced(word[0]) else MAX_WORD_LETTERS
        letters = sum(1 for c in word if unicodedata.category(c)[0] == "L")
        if letters > limit:
            raise InputLimitError(f"the word {word[:24]}... has {letters:,} letters; words are limited to {limit} letters")


def _check_spelt_length(result: str) -> None:
    """An InputLimitError for text that spells out to more than twice :data:`MAX_TEXT_CHARS`."""
    if len(result) > 2 * MAX_TEXT_CHARS:
        raise InputLimitError(
            f"the text reads as {len(result):,} characters once numbers and symbols are spelt out; "
            f"usdface reads at most {2 * MAX_TEXT_CHARS:,}: split it into several lines"
        )


def _check_other(result: str, given: str) -> None:
    if not any(_is_word_char(c) for c in result):
        shown = given if len(given) <= 60 else given[:57] + "..."
        raise TextError(f"nothing to pronounce in the text {shown!r}")
    _check_spelt_length(result)
