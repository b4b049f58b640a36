"""espeak-ng's rendering of a transcript in any language: its audio and its exact IPA phone times.

A voiceless stop after a phone starts at its closure, not at its release
(where espeak-ng's phoneme event puts it): the lips close then; after a
pause it starts at its release (:func:`closure_starts`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .. import ipa
from ..errors import TextError
from ..track import SILENCE, PhonemeSegment
from . import espeak
from . import text as text_module
from .audio import SAMPLE_RATE, from_samples
from .lip_closures import hop_levels, silence_starts

# Hops (lip_closures.CLOSURE_HOP_S) more than this many dB below the
# rendering's loudest (99th percentile) hop are silence: a voiceless stop's
# closure, walked back from its release over such hops, starts where they start.
CLOSURE_BELOW_DB = 35.0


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


def closure_starts(segments: Sequence[PhonemeSegment], samples: np.ndarray, sample_rate: int) -> list[PhonemeSegment]:
    """``segments`` with each voiceless stop after a phone starting at its closure (the silence before its release).

    espeak-ng's phoneme event for a voiceless stop is at its release; its
    closure is the near-silence (:data:`CLOSURE_BELOW_DB`) at the end of the
    phone before (:func:`usdface.speech.lip_closures.silence_starts`). After
    a pause the stop keeps its start.
    """
    return silence_starts(segments, hop_levels(samples, sample_rate), sample_rate, CLOSURE_BELOW_DB, voiceless_stop)
