"""SubRip (``.srt``) and WebVTT (``.vtt``) captions of a shot's words.

Words are grouped into captions the way subtitle guides advise: a caption
ends at a pause of at least :data:`PAUSE` seconds, or before it would pass
:data:`MAX_WORDS` words or :data:`MAX_CHARACTERS` characters. Each caption
runs from its first word's start to its last word's end (millisecond times).
:func:`caption_cues` is also what ``usdface render --movie --captions`` burns
into the review movie.

Words of scripts written without spaces (Han, kana, Thai, Lao, Khmer,
Myanmar) join without one. The shot's language goes where the format has a
place for it: WebVTT's cue-text language span (``<lang fr>...</lang>``,
for a shot in a language other than the default en-us); SubRip has none.
"""

from __future__ import annotations

import datetime
import difflib
import unicodedata
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import srt
import webvtt

from ..track import DEFAULT_LANGUAGE
from .model import ShotTrack, Word

PAUSE = 0.3
MAX_WORDS = 7
MAX_CHARACTERS = 42


@dataclass(frozen=True)
class Caption:
    """One caption: ``text`` shown from ``start`` to ``end`` seconds."""

    start: float
    end: float
    text: str


#: Scripts written without spaces between words (the first word of their characters' Unicode names).
UNSPACED_SCRIPTS = frozenset({"CJK", "HIRAGANA", "KATAKANA", "HALFWIDTH", "THAI", "LAO", "KHMER", "MYANMAR", "IDEOGRAPHIC"})


def _unspaced(character: str) -> bool:
    return unicodedata.name(character, "").split(" ", 1)[0] in UNSPACED_SCRIPTS


def joined(texts: Sequence[str]) -> str:
    """Words as a line: a space between two, except between words of a script written without spaces.

    >>> joined(["Bob,", "of", "the", "valley."]), joined(["你好", "世界"]), joined(["東京", "Tower"])
    ('Bob, of the valley.', '你好世界', '東京 Tower')
    """
    line = ""
    for text in texts:
        if line and text and not (_unspaced(line[-1]) and _unspaced(text[0])):
            line += " "
        line += text
    return line


def caption_cues(words: Sequence[Word]) -> list[Caption]:
    """The captions of ``words`` (in time order)."""
    groups: list[list[Word]] = []
    for word in words:
        group = groups[-1] if groups else None
        if (
            group is None
            or word.start - group[-1].end >= PAUSE
            or len(group) >= MAX_WORDS
            or len(joined([w.text for w in (*group, word)])) > MAX_CHARACTERS
        ):
            groups.append([word])
        else:
            group.append(word)
    return [Caption(round(g[0].start, 3), round(g[-1].end, 3), joined([w.text for w in g])) for g in groups]


def _normalised(text: str) -> str:
    return "".join(ch for ch in text.lower() if ch.isalnum() or ch == "'")


def as_written(words: Sequence[Word], transcript: str) -> list[Word]:
    """``words`` spelled as in ``transcript`` (case, punctuation), aligned word by word.

    The spoken words and the transcript's need not agree one for one: a
    transcript word with no spoken word of its own (a "the" the aligner
    folded into its neighbour) joins the word before it, and transcript words
    spoken as other words ("23" said as "twenty three") become one caption
    word spanning them. When the two hardly agree at all the spoken words are
    kept as they are.

    >>> spoken = [Word("bob", 0.0, 0.3, 0), Word("of", 0.4, 0.6, 1), Word("valley", 0.6, 1.0, 2)]
    >>> [w.text for w in as_written(spoken, "Bob, of the valley.")]
    ['Bob,', 'of the', 'valley.']
    """
    tokens = transcript.split()
    if not tokens or not words:
        return list(words)
    matcher = difflib.SequenceMatcher(None, [_normalised(t) for t in tokens], [_normalised(w.text) for w in words], autojunk=False)
    agreed = sum(block.size for block in matcher.get_matching_blocks())
    if agreed == 0 or 2 * agreed < min(len(tokens), len(words)):
        return list(words)
    written: list[Word] = []
    leading: list[str] = []  # transcript words before the first spoken one
    for tag, i1, i2, j1, j2 in matcher.get_opcodes():
        if tag == "equal" or (tag == "replace" and i2 - i1 == j2 - j1):
            written += [Word(tokens[i], words[j].start, words[j].end, words[j].index) for i, j in zip(range(i1, i2), range(j1, j2))]
        elif tag == "replace":
            written.append(Word(" ".join(tokens[i1:i2]), words[j1].start, words[j2 - 1].end, words[j1].index))
        elif tag == "insert":  # spoken words the transcript lacks
            written += words[j1:j2]
        elif written:  # "delete": transcript words with no spoken word of their own
            last = written[-1]
            written[-1] = Word(" ".join([last.text, *tokens[i1:i2]]), last.start, last.end, last.index)
        else:
            leading += tokens[i1:i2]
    if leading and written:
        first = written[0]
        written[0] = Word(" ".join([*leading, first.text]), first.start, first.end, first.index)
    return written


def shot_captions(shot: str | Path) -> list[Caption]:
    """The captions of the shot at ``shot`` (words as the transcript writes them, when it matches)."""
    return track_captions(ShotTrack.from_shot(shot))


def track_captions(track: ShotTrack) -> list[Caption]:
    """The captions of a shot's composed track."""
    return caption_cues(as_written(track.words(), track.transcript))


def _timestamp(seconds: float) -> str:
    milliseconds = int(round(seconds * 1000))
    hours, rest = divmod(milliseconds, 3_600_000)
    minutes, rest = divmod(rest, 60_000)
    return f"{hours:02d}:{minutes:02d}:{rest // 1000:02d}.{rest % 1000:03d}"


def to_srt(captions: Sequence[Caption]) -> str:
    """SubRip text of ``captions``."""
    return srt.compose(
        [
            srt.Subtitle(number, datetime.timedelta(seconds=c.start), datetime.timedelta(seconds=c.end), c.text)
            for number, c in enumerate(captions, 1)
        ]
    )


def to_webvtt(captions: Sequence[Caption], language: str = DEFAULT_LANGUAGE) -> str:
    """WebVTT text of ``captions``; a ``language`` other than en-us marks each cue's text with a ``<lang>`` span."""
    document = webvtt.WebVTT()
    for caption in captions:
        text = _escaped(caption.text) if language == DEFAULT_LANGUAGE else f"<lang {language}>{_escaped(caption.text)}</lang>"
        document.captions.append(webvtt.Caption(_timestamp(caption.start), _timestamp(caption.end), text))
    return document.content


def _escaped(text: str) -> str:
    """Cue text as WebVTT reads it: ``&``, ``<`` and ``>`` as character references."""
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def export_srt(shot: Path) -> bytes:
    """The registry's SubRip exporter."""
    return to_srt(shot_captions(shot)).encode()


def export_webvtt(shot: Path) -> bytes:
    """The registry's WebVTT exporter."""
    track = ShotTrack.from_shot(shot)
    return to_webvtt(track_captions(track), track.language).encode()
