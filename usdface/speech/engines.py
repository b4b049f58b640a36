"""Text-to-speech engines by name, and speaking with one.

Engines register themselves (:func:`~usdface.speech.synthesis.register`);
the first lookup loads the built-in ones (:data:`BUILTIN_MODULES`), so
importing this module loads no engine.

>>> sorted(engines())
['espeak-ng', 'flite']
>>> get_engine("espeak-ng").name
'espeak-ng'
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from importlib import import_module
from typing import TYPE_CHECKING

from ..errors import SpeechEngineError
from ..track import PhonemeTrack
from .synthesis import SpeechEngine, registered

if TYPE_CHECKING:
    from .lexicon import Lexicon

#: The modules of this package that register the built-in engines when they load.
BUILTIN_MODULES = ("espeak", "flite")


def engines() -> Mapping[str, SpeechEngine]:
    """The registered engines by name (the built-in ones load on first use)."""
    for module in BUILTIN_MODULES:
        import_module(f".{module}", __package__)
    return registered()


def get_engine(name: str) -> SpeechEngine:
    """The engine called ``name``; :class:`SpeechEngineError` names the known ones."""
    known = engines()
    if name not in known:
        raise SpeechEngineError(f"unknown speech engine {name!r}; known: {', '.join(sorted(known))}")
    return known[name]


def synthesize(
    text: str,
    out_wav: str | os.PathLike[str] | None = None,
    engine: str = "espeak-ng",
    voice: str | None = None,
    rate: float | None = None,
    pitch: float | None = None,
    volume: float | None = None,
    lexicon: Lexicon | None = None,
) -> PhonemeTrack:
    """Speak ``text`` into ``out_wav`` (a temporary WAV when None) and return its timed phonemes.

    ``rate`` is in words per minute (80–450, 175 normal), ``pitch`` 0–100
    (50 normal), ``volume`` 0–200 (100 normal); None keeps the engine's
    default. The durations sum exactly to the audio's length. A word in
    ``lexicon`` (:mod:`usdface.speech.lexicon`) is spoken as the lexicon
    says, and its phonemes are the lexicon's (espeak-ng; flite cannot be
    given a pronunciation and raises :class:`~usdface.errors.OptionError`).
    """
    return get_engine(engine).synthesize(text, out_wav, voice=voice, rate=rate, pitch=pitch, volume=volume, lexicon=lexicon).track
