"""Recorded dialogue to timed phonemes in any language: it picks the aligner or the recogniser for the language."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

from ..languages import DEFAULT_LANGUAGE, is_english
from ..track import PhonemeTrack
from .align import align_audio
from .audio import Audio, load_audio
from .recognize import recognize_audio

if TYPE_CHECKING:
    from .lexicon import Lexicon


def phonemes_for_audio(audio: str | os.PathLike[str] | Audio, transcript: str | None = None,
                       language: str = DEFAULT_LANGUAGE, lexicon: Lexicon | None = None) -> PhonemeTrack:
    """Align ``audio`` with ``transcript`` when one is given, else recognise its phones.

    ``audio`` is a file, or one already read with :func:`~usdface.speech.audio.load_audio`.
    ``language`` is an espeak-ng language code or voice: English (``en``,
    ``en-us``, ``gmw/en-GB-x-rp`` ...) gives ARPAbet phonemes
    (:func:`~usdface.speech.align.align_audio`,
    :func:`~usdface.speech.recognize.recognize_audio`); any other language
    gives IPA phones (:mod:`usdface.speech.align_language`). A word of the
    transcript in ``lexicon`` (:mod:`usdface.speech.lexicon`, in the line's
    language) is said as the lexicon says; recognition takes no lexicon.
    """
    loaded = audio if isinstance(audio, Audio) else load_audio(audio)
    if not is_english(language):
        from .align_language import phonemes_for_audio_in  # only another language's sync loads it

        return phonemes_for_audio_in(loaded, transcript, language, lexicon)
    if transcript is None:
        return recognize_audio(loaded)
    return align_audio(loaded, transcript, lexicon=lexicon)
