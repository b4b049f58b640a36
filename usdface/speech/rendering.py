"""espeak-ng's rendering of a transcript in any language: its audio and its exact IPA phone times.

A voiceless stop after a phone starts at its closure, not at its release
(where espeak-ng's phoneme event puts it): the lips close then; after a
pause it starts at its release (:func:`closure_starts`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from .. import ipa
from ..errors import TextError
from ..track import SILENCE, PhonemeSegment
from . import espeak
from . import text as text_module
from .audio import SAMPLE_RATE, from_samples

# Hops of 2.5 ms more than this many dB below the rendering's loudest (99th
# percentile) hop are silence: a voiceless stop's closure, walked back from
# its release over such hops, starts where they start.
CLOSURE_BELOW_DB = 35.0
CLOSURE_HOP_S = 0.0025
MAX_CLOSURE_S = 0.2  # the longest closure: a stop longer than this holds a pause


@dataclass(frozen=True)
class Rendering:
    """espeak-ng's rendering of a transcript: 16 kHz samples and its timed IPA phones (closures included)."""

    samples: np.ndarray
    segments: tuple[PhonemeSegment, ...]
    engine: str
    spoken: str


def render(transcript: str, language: str, rate: float | None = None, pitch: float | None = None) -> Rendering:
    """espeak-ng's rendering of ``transcript`` in ``language`` (a voice: ``fr``, ``cs+m3`` ...), closures included."""
    spoken = text_module.normalise(transcript, language=espeak.voice_language(language))
    if not spoken.strip():
        raise TextError(f"the transcript {transcript!r} has no words to align")
    raw = espeak.raw_synthesis(spoken, language, ipa=True, rate=rate, pitch=pitch)
    if raw.pcm.size == 0:
        raise TextError(f"espeak-ng said nothing for the transcript {transcript!r}")
    segments = espeak.ipa_track_segments(raw, spoken, espeak.ipa_words(spoken, language), language)
    samples = from_samples(raw.pcm.astype(np.float32) / 32768.0, raw.sample_rate).samples
    return Rendering(samples, tuple(closure_starts(segments, samples, SAMPLE_RATE)), f"espeak-ng {raw.version} voice {language}", spoken)


def voiceless_stop(phone: str) -> bool:
    """Whether ``phone`` is a voiceless stop or affricate (its closure is silent).

    >>> voiceless_stop("p"), voiceless_stop("ts"), voiceless_stop("b"), voiceless_stop("m")
    (True, True, False, False)
    """
    if phone == SILENCE:
        return False
    first = ipa.features(phone).segments[0]
    return first.kind == ipa.CONSONANT and first.manner == "stop" and not first.voiced


def hop_levels(samples: np.ndarray, sample_rate: int) -> np.ndarray:
    """The level (dB of the mean power) of each :data:`CLOSURE_HOP_S` hop of ``samples``."""
    hop = max(int(round(CLOSURE_HOP_S * sample_rate)), 1)
    count = samples.size // hop
    power = np.mean(samples[: count * hop].astype(np.float64).reshape(count, hop) ** 2, axis=1)
    return 10.0 * np.log10(power + 1e-12)


def closure_starts(segments: Sequence[PhonemeSegment], samples: np.ndarray, sample_rate: int) -> list[PhonemeSegment]:
    """``segments`` with each voiceless stop after a phone starting at its closure (the silence before its release).

    espeak-ng's phoneme event for a voiceless stop is at its release; its
    closure is the near-silence (:data:`CLOSURE_BELOW_DB`) at the end of the
    phone before, at most :data:`MAX_CLOSURE_S`, and never more than that
    phone less 10 ms. After a pause the stop keeps its start
    (:func:`silence_starts`).
    """
    return silence_starts(segments, hop_levels(samples, sample_rate), sample_rate, CLOSURE_BELOW_DB, voiceless_stop)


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
