"""Recorded speech in a language other than English: alignment with a transcript, phone classes without one.

Work in progress (issue 24); see :func:`phonemes_for_audio_in`.
"""

from __future__ import annotations

from ..errors import OptionError
from ..track import PhonemeTrack
from .audio import Audio


def phonemes_for_audio_in(audio: Audio, transcript: str | None, language: str) -> PhonemeTrack:
    """The phones of ``audio`` in ``language`` (not English): aligned with ``transcript``, else recognised."""
    raise OptionError(f"alignment in language {language!r} is not available yet")
