"""The speech front end: text or recorded audio to a timed :class:`~usdface.track.PhonemeTrack`.

- :func:`synthesize` speaks text with a TTS engine (espeak-ng or flite) and
  returns the engine's own phoneme timing; the track's ``audio`` is the WAV.
- :func:`align` aligns a recording with its transcript (pocketsphinx).
- :func:`recognize` recognises phones in a recording without a transcript.
- :func:`phonemes_for_audio` picks one of the two, in English or any other language.
- :func:`read_lexicon` reads a pronunciation lexicon (:class:`Lexicon`) that
  the others take as ``lexicon=``: its words are said as it says.

Every track runs from 0 to the audio's duration with ``SIL`` in the gaps.
The names load on first use, so importing one module of the package (such
as :mod:`usdface.speech.audio`) loads neither an engine nor the aligner.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..lazy import load_on_first_use

if TYPE_CHECKING:
    from .align import align
    from .dialogue import phonemes_for_audio
    from .engines import engines, get_engine, synthesize
    from .lexicon import Lexicon, read_lexicon
    from .recognize import recognize
    from .synthesis import Mark, SpeechEngine, Synthesis

__all__ = [
    "Lexicon",
    "Mark",
    "SpeechEngine",
    "Synthesis",
    "align",
    "engines",
    "get_engine",
    "phonemes_for_audio",
    "read_lexicon",
    "recognize",
    "synthesize",
]

_LAZY = {
    "Lexicon": ".lexicon",
    "read_lexicon": ".lexicon",
    "Mark": ".synthesis",
    "SpeechEngine": ".synthesis",
    "Synthesis": ".synthesis",
    "align": ".align",
    "phonemes_for_audio": ".dialogue",
    "engines": ".engines",
    "get_engine": ".engines",
    "synthesize": ".engines",
    "recognize": ".recognize",
}


load_on_first_use(__name__)
