"""SubRip (``.srt``) and WebVTT (``.vtt``) captions of a shot's words.

Words are grouped into captions the way subtitle guides advise: a caption
ends at a pause of at least :data:`PAUSE` seconds, or before it would pass
:data:`MAX_WORDS` words or :data:`MAX_CHARACTERS` characters. Each caption
runs from its first word's start to its last word's end (millisecond times).
:func:`caption_cues` is also what ``usdface render --movie --captions`` burns
into the review movie.
"""

from __future__ import annotations

import datetime
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import srt
import webvtt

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


def caption_cues(words: Sequence[Word]) -> list[Caption]:
    """The captions of ``words`` (in time order)."""
    groups: list[list[Word]] = []
    for word in words:
        group = groups[-1] if groups else None
        if (
            group is None
            or word.start - group[-1].end >= PAUSE
            or len(group) >= MAX_WORDS
            or len(" ".join(w.text for w in (*group, word))) > MAX_CHARACTERS
        ):
            groups.append([word])
        else:
            group.append(word)
    return [Caption(round(g[0].start, 3), round(g[-1].end, 3), " ".join(w.text for w in g)) for g in groups]


def _normalised(text: str) -> str:
    return "".join(ch for ch in text.lower() if ch.isalnum() or ch == "'")


def as_written(words: Sequence[Word], transcript: str) -> list[Word]:
    """``words`` spelled as in ``transcript`` (case, punctuation) when the two agree word for word."""
    tokens = transcript.split()
    if len(tokens) != len(words) or any(_normalised(t) != _normalised(w.text) for t, w in zip(tokens, words)):
        return list(words)
    return [Word(token, w.start, w.end, w.index) for token, w in zip(tokens, words)]


def shot_captions(shot: str | Path) -> list[Caption]:
    """The captions of the shot at ``shot`` (words as the transcript writes them, when it matches)."""
    track = ShotTrack.from_shot(shot)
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


def to_webvtt(captions: Sequence[Caption]) -> str:
    """WebVTT text of ``captions``."""
    document = webvtt.WebVTT()
    for caption in captions:
        document.captions.append(webvtt.Caption(_timestamp(caption.start), _timestamp(caption.end), caption.text))
    return document.content


def export_srt(shot: Path) -> bytes:
    """The registry's SubRip exporter."""
    return to_srt(shot_captions(shot)).encode()


def export_webvtt(shot: Path) -> bytes:
    """The registry's WebVTT exporter."""
    return to_webvtt(shot_captions(shot)).encode()
