"""Lip closures placed by the signal and the phones' features, in any language, after an alignment.

In English (:func:`english_closures`) a bilabial stop after a phone starts
where the silence of its closure starts, and each lip closure's end moves
by a few milliseconds for its class and what follows, both fitted on
English voices. In other languages a stop after a pause starts at its
release (:func:`stop_releases`); an m that opens into a vowel or
approximant ends at the strongest rise of the level from its murmur, up to
:data:`MURMUR_WINDOW_S` later (:func:`murmur_releases`); and each lip
closure's end moves by a few milliseconds for its class (nasal, voiced or
voiceless stop) and what it runs into (a rounded phone, another vowel or
approximant, a consonant, a pause: :func:`bilabial_releases`). The window
and the shifts are fitted (``data/lip_closures.toml`` says how, and how
they are held out).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from .. import ipa
from ..track import SILENCE, PhonemeSegment
from .audio import frame_levels_db

DATA_FILE = Path(__file__).resolve().parent / "data" / "lip_closures.toml"
CLOSURE_HOP_S = 0.0025  # the hop of the levels a closure's silence is found in (hop_levels)
MAX_CLOSURE_S = 0.2  # the longest closure: a stop longer than this holds a pause
_FITTED = tomllib.loads(DATA_FILE.read_text(encoding="utf-8"))
# A bilabial closure (its release_class) running into a phone (its
# release_context) ends this much later (earlier where negative):
# :func:`bilabial_releases`.
BILABIAL_RELEASE_S: dict[tuple[str, str], float] = {
    (closure, context): float(seconds)
    for closure, contexts in _FITTED["bilabial_release_s"].items() for context, seconds in contexts.items()
}
# A bilabial nasal's end, where its murmur opens into the next phone, moves to
# the strongest rise of the level up to this much later (:func:`murmur_releases`).
MURMUR_WINDOW_S = float(_FITTED["murmur"]["window_s"])
# English: a bilabial stop's closure is the hops this many dB under the
# loudest (the 99th percentile) before it; its end moves as in
# BILABIAL_RELEASE_S, by the English fit (:func:`english_closures`).
ENGLISH_CLOSURE_BELOW_DB: float | None = _FITTED["english"].get("closure_below_db")
ENGLISH_RELEASE_S: dict[tuple[str, str], float] = {
    (closure, context): float(seconds)
    for closure, contexts in _FITTED["english"]["bilabial_release_s"].items() for context, seconds in contexts.items()
}
MURMUR_HOP_S = 0.0025  # the level's hop, and its Hann window of 10 ms
MURMUR_SPAN = 4  # the rise: the mean level of this many hops after less that of as many before


def _onset(phone: str) -> ipa.Segment | None:
    """The first segment of an IPA phone (None for silence)."""
    return None if phone == SILENCE else ipa.features(phone).segments[0]


def _stop(phone: str) -> bool:
    """Whether ``phone`` starts with a stop closure (a stop or an affricate, voiced or not)."""
    first = _onset(phone)
    if first is None:
        return False
    return first.kind == ipa.CONSONANT and first.manner == "stop"


def stop_releases(segments: Sequence[PhonemeSegment], samples: np.ndarray, sample_rate: int) -> list[PhonemeSegment]:
    """``segments`` with each stop after a pause, at the start, or longer than :data:`MAX_CLOSURE_S` starting at its release.

    After a pause (and at the start of the audio) a stop's closure is part of
    the silence, and the stop starts at its release, as espeak-ng's phoneme
    events and :func:`usdface.speech.rendering.closure_starts` have it. A forced aligner cannot see
    where silence turns into closure, and it may run a pause into the stop
    after it: a stop that long is a pause and then a stop. The release is
    the strongest rise of the level (5 ms windows, :data:`CLOSURE_HOP_S`
    apart, the mean of two after less the mean of two before) inside the
    stop, leaving it at least 10 ms; the time before it joins the pause
    before, or becomes one.
    """
    hop = max(int(round(CLOSURE_HOP_S * sample_rate)), 1)
    levels = frame_levels_db(samples, sample_rate, CLOSURE_HOP_S, 2 * CLOSURE_HOP_S)
    result = list(segments)
    index = 0
    while index < len(result):
        segment = result[index]
        before = result[index - 1] if index else None
        touching = before is not None and abs(before.end - segment.start) <= 1e-9
        after_pause = before is None or (touching and before.is_silence)
        too_long = touching and not after_pause and segment.end - segment.start > MAX_CLOSURE_S
        if not _stop(segment.phoneme) or not (after_pause or too_long):
            index += 1
            continue
        floor = before.start + 0.01 if before is not None else 0.0
        first = max(int(math.ceil(max(segment.start, floor) * sample_rate / hop)), 2)
        last = min(int((segment.end - 0.01) * sample_rate / hop), levels.size - 3)
        if last <= first:
            index += 1
            continue
        hops = np.arange(first, last)
        rise = (levels[hops + 1] + levels[hops + 2] - levels[hops - 1] - levels[hops]) / 2.0
        start = float(hops[int(np.argmax(rise))]) * hop / sample_rate
        if before is None:
            if start > 0.01:
                result[index] = replace(segment, start=start)
                result.insert(0, PhonemeSegment(SILENCE, 0.0, start))
                index += 1
        elif before.is_silence:
            result[index] = replace(segment, start=start)
            result[index - 1] = replace(before, end=start)
        else:
            result[index] = replace(segment, start=start)
            result.insert(index, PhonemeSegment(SILENCE, segment.start, start))
            index += 1
        index += 1
    return result


def hop_levels(samples: np.ndarray, sample_rate: int) -> np.ndarray:
    """The level (dB of the mean power) of each :data:`CLOSURE_HOP_S` hop of ``samples``."""
    hop = max(int(round(CLOSURE_HOP_S * sample_rate)), 1)
    count = samples.size // hop
    power = np.mean(samples[: count * hop].astype(np.float64).reshape(count, hop) ** 2, axis=1)
    return 10.0 * np.log10(power + 1e-12)


def silence_starts(segments: Sequence[PhonemeSegment], levels: np.ndarray, sample_rate: int, below_db: float,
                   closes: Callable[[str], bool]) -> list[PhonemeSegment]:
    """``segments`` with each phone that ``closes`` after a phone starting where the near-silence before it starts.

    ``levels`` are the audio's :func:`hop_levels`; a hop is near-silent
    ``below_db`` under the loudest hops (their 99th percentile). The silence
    is taken from the end of the phone before, at most
    :data:`MAX_CLOSURE_S` of it and never all but its first 10 ms; a phone
    after a pause keeps its start.
    """
    hop = max(int(round(CLOSURE_HOP_S * sample_rate)), 1)
    count = levels.size
    if count == 0:
        return list(segments)
    quiet = levels < float(np.percentile(levels, 99)) - below_db
    result = list(segments)
    for index in range(1, len(result)):
        segment, before = result[index], result[index - 1]
        if before.is_silence or abs(before.end - segment.start) > 1e-9 or not closes(segment.phoneme):
            continue
        stop = int(segment.start * sample_rate) // hop
        limit = max(int(math.ceil((before.start + 0.01) * sample_rate / hop)), stop - int(MAX_CLOSURE_S * sample_rate / hop))
        first = stop
        while first - 1 >= limit and first - 1 < count and quiet[first - 1]:
            first -= 1
        if first < stop:
            start = first * hop / sample_rate
            result[index] = replace(segment, start=start)
            result[index - 1] = replace(before, end=start)
    return result


def bilabial_stop(phone: str) -> bool:
    """Whether ``phone`` starts with a bilabial stop (voiced or not).

    >>> bilabial_stop("p"), bilabial_stop("b"), bilabial_stop("m"), bilabial_stop("t")
    (True, True, False, False)
    """
    first = _onset(phone)
    return first is not None and _stop(phone) and first.place == "bilabial"


def bilabial(phone: str) -> bool:
    """Whether ``phone`` starts with the lips closed or nearly (a bilabial stop, nasal or fricative).

    >>> bilabial("m"), bilabial("β"), bilabial("pf"), bilabial("w"), bilabial("f")
    (True, True, True, False, False)
    """
    first = _onset(phone)
    if first is None:
        return False
    return first.kind == ipa.CONSONANT and first.place == "bilabial" and first.manner != "approximant"


def rounded(phone: str) -> bool:
    """Whether ``phone`` starts with the lips rounded: a close or close-mid rounded vowel, or a rounded approximant.

    >>> rounded("u"), rounded("ø"), rounded("w"), rounded("ɔ"), rounded("a")
    (True, True, True, False, False)
    """
    first = _onset(phone)
    if first is None:
        return False
    if not first.rounded:
        return False
    return first.height >= 0.5 if first.kind == ipa.VOWEL else first.manner == "approximant"


def bilabial_nasal(phone: str) -> bool:
    """Whether ``phone`` starts with a bilabial nasal.

    >>> bilabial_nasal("m"), bilabial_nasal("mʲ"), bilabial_nasal("b"), bilabial_nasal("n")
    (True, True, False, False)
    """
    first = _onset(phone)
    if first is None:
        return False
    return first.kind == ipa.CONSONANT and first.place == "bilabial" and first.manner == "nasal"


def opens(phone: str) -> bool:
    """Whether ``phone`` starts with the mouth open: a vowel or a central approximant.

    >>> opens("a"), opens("j"), opens("w"), opens("l"), opens("d"), opens(SILENCE)
    (True, True, True, False, False, False)
    """
    first = _onset(phone)
    if first is None:
        return False
    return first.kind == ipa.VOWEL or first.manner == "approximant"


def murmur_releases(segments: Sequence[PhonemeSegment], samples: np.ndarray, sample_rate: int,
                    window_s: float = MURMUR_WINDOW_S) -> list[PhonemeSegment]:
    """``segments`` with each bilabial nasal that runs into a phone ending where its murmur opens, up to ``window_s`` later.

    The lips open where the level rises from the nasal murmur into the next
    phone: the end moves to the strongest rise (the mean level, Hann windows
    of 10 ms every :data:`MURMUR_HOP_S`, of :data:`MURMUR_SPAN` hops after
    less that of as many before) from the current end to ``window_s`` later,
    never earlier and leaving both phones 10 ms, where the next phone
    :func:`opens`. See :data:`MURMUR_WINDOW_S`.
    """
    result = list(segments)
    if window_s <= 0:
        return result
    hop = max(int(round(MURMUR_HOP_S * sample_rate)), 1)
    length = 4 * hop
    weights = np.hanning(length) ** 2
    for index in range(len(result) - 1):
        segment, after = result[index], result[index + 1]
        if abs(segment.end - after.start) > 1e-9 or not bilabial_nasal(segment.phoneme) or not opens(after.phoneme):
            continue
        first = max(int(round(segment.end * sample_rate / hop)), int(math.ceil((segment.start + 0.01) * sample_rate / hop)))
        last = int(round(min(segment.end + window_s, after.end - 0.01) * sample_rate / hop))
        if last < first:
            continue
        centres = np.arange(first - MURMUR_SPAN, last + MURMUR_SPAN) * hop
        offsets = centres[:, None] - length // 2 + np.arange(length)[None, :]
        inside = (offsets >= 0) & (offsets < samples.size)
        window = np.where(inside, np.asarray(samples, dtype=np.float64)[np.clip(offsets, 0, max(samples.size - 1, 0))], 0.0)
        levels = 10.0 * np.log10((window ** 2 * weights).sum(axis=1) + 1e-12)
        sums = np.concatenate(([0.0], np.cumsum(levels)))
        at = np.arange(MURMUR_SPAN, MURMUR_SPAN + last - first + 1)
        rise = (sums[at + MURMUR_SPAN] - 2.0 * sums[at] + sums[at - MURMUR_SPAN]) / MURMUR_SPAN
        end = float(first + int(np.argmax(rise))) * hop / sample_rate
        if segment.start < end < after.end and abs(end - segment.end) > 1e-9:
            result[index] = replace(segment, end=end)
            result[index + 1] = replace(after, start=end)
    return result


def release_class(phone: str) -> str | None:
    """The class of a bilabial closure for :data:`BILABIAL_RELEASE_S`: ``nasal``, ``voiced`` or ``voiceless`` (a stop), else None.

    >>> release_class("m"), release_class("bʰ"), release_class("pf"), release_class("β"), release_class("t")
    ('nasal', 'voiced', 'voiceless', None, None)
    """
    first = _onset(phone)
    if first is None or not bilabial(phone):
        return None
    if first.manner == "nasal":
        return "nasal"
    if first.manner == "stop":
        return "voiced" if first.voiced else "voiceless"
    return None


def release_context(phone: str) -> str:
    """What a bilabial closure runs into, for :data:`BILABIAL_RELEASE_S`: ``pause``, ``rounded``, ``open`` or ``consonant``.

    >>> [release_context(p) for p in (SILENCE, "u", "w", "a", "j", "l", "t")]
    ['pause', 'rounded', 'rounded', 'open', 'open', 'consonant', 'consonant']
    """
    if phone == SILENCE:
        return "pause"
    if rounded(phone):
        return "rounded"
    return "open" if opens(phone) else "consonant"


def bilabial_releases(segments: Sequence[PhonemeSegment],
                      shifts: Mapping[tuple[str, str], float] = BILABIAL_RELEASE_S) -> list[PhonemeSegment]:
    """``segments`` with each bilabial closure ending ``shifts[class, context]`` later (earlier where negative).

    The key is the closure's :func:`release_class` and the
    :func:`release_context` of the phone it runs into; a closure must touch
    that phone, and each phone keeps at least 5 ms. See
    :data:`BILABIAL_RELEASE_S`.
    """
    result = list(segments)
    if not shifts:
        return result
    for index in range(len(result) - 1):
        segment, after = result[index], result[index + 1]
        if abs(segment.end - after.start) > 1e-9:
            continue
        kind = release_class(segment.phoneme)
        seconds = shifts.get((kind, release_context(after.phoneme)), 0.0) if kind else 0.0
        if not seconds:
            continue
        end = min(max(segment.end + seconds, segment.start + 0.005), after.end - 0.005)
        if segment.start < end < after.end:
            result[index] = replace(segment, end=end)
            result[index + 1] = replace(after, start=end)
    return result


def english_ipa(phoneme: str) -> str:
    """The IPA phone of an English ARPAbet ``phoneme`` (AX and YU, which the aligner never gives, by ``[english.ipa]``).

    >>> english_ipa("P"), english_ipa("AX")
    ('p', 'ə')
    """
    extra = _FITTED["english"]["ipa"]
    return str(extra[phoneme]) if phoneme in extra else ipa.from_arpabet(phoneme)


def english_closures(segments: Sequence[PhonemeSegment], levels: np.ndarray, sample_rate: int,
                     below_db: float | None = ENGLISH_CLOSURE_BELOW_DB,
                     shifts: Mapping[tuple[str, str], float] = ENGLISH_RELEASE_S) -> list[PhonemeSegment]:
    """English (ARPAbet) ``segments`` with their lip closures placed by the signal.

    A bilabial stop after a phone starts where the near-silence before it
    starts (:func:`silence_starts` on the audio's ``levels``, its
    :func:`hop_levels`; hops ``below_db`` under the loudest; None leaves the
    starts): the lips close there, and forced alignment tends to start the
    stop later. Then each
    bilabial closure's end moves by ``shifts`` (:func:`bilabial_releases`).
    See :data:`ENGLISH_CLOSURE_BELOW_DB` and :data:`ENGLISH_RELEASE_S`.
    """
    named = [s if s.is_silence else replace(s, phoneme=english_ipa(s.phoneme)) for s in segments]
    if below_db is not None:
        named = silence_starts(named, levels, sample_rate, below_db, bilabial_stop)
    named = bilabial_releases(named, shifts)
    return [replace(moved, phoneme=segment.phoneme) for segment, moved in zip(segments, named, strict=True)]
