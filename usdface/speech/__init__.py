"""The speech front end: text or recorded audio to a timed :class:`~usdface.track.PhonemeTrack`.

- :func:`synthesize` speaks text with a TTS engine (espeak-ng or flite) and
  returns the engine's own phoneme timing; the track's ``audio`` is the WAV.
- :func:`align` aligns a recording with its transcript (pocketsphinx).
- :func:`recognize` recognises phones in a recording without a transcript.
- :func:`phonemes_for_audio` picks one of the two.

Every track runs from 0 to the audio's duration with ``SIL`` in the gaps.
"""

from __future__ import annotations

import os

from ..track import PhonemeTrack
from .align import align, align_audio
from .audio import Audio, load_audio
from .engines import Mark, SpeechEngine, Synthesis, engines, get_engine
from .recognize import recognize, recognize_audio

__all__ = [
    "Mark",
    "SpeechEngine",
    "Synthesis",
    "align",
    "engines",
    "get_engine",
    "phonemes_for_audio",
    "recognize",
    "synthesize",
]


def synthesize(
    text: str,
    out_wav: str | os.PathLike[str] | None = None,
    engine: str = "espeak-ng",
    voice: str | None = None,
    rate: float | None = None,
    pitch: float | None = None,
    volume: float | None = None,
) -> PhonemeTrack:
    """Speak ``text`` into ``out_wav`` (a temporary WAV when None) and return its timed phonemes.

    ``rate`` is in words per minute (80–450, 175 normal), ``pitch`` 0–100
    (50 normal), ``volume`` 0–200 (100 normal); None keeps the engine's
    default. The durations sum exactly to the audio's length.
    """
    return get_engine(engine).synthesize(text, out_wav, voice=voice, rate=rate, pitch=pitch, volume=volume).track


def phonemes_for_audio(audio: str | os.PathLike[str] | Audio, transcript: str | None = None) -> PhonemeTrack:
    """Align ``audio`` with ``transcript`` when one is given, else recognise its phones.

    ``audio`` is a file, or one already read with :func:`~usdface.speech.audio.load_audio`.
    """
    loaded = audio if isinstance(audio, Audio) else load_audio(audio)
    if transcript is None:
        return recognize_audio(loaded)
    return align_audio(loaded, transcript)
