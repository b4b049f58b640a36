"""What every text-to-speech engine shares: its results, its base class and the registry of engines.

An engine turns text into a WAV file plus the :class:`~usdface.track.PhonemeTrack`
of what it said, timed from the engine itself. A :class:`SpeechEngine` says
only how to speak (:meth:`SpeechEngine.speak`); writing the WAV and covering
the audio with phonemes are the same for every engine. Engines add
themselves to the registry with :func:`register`.

>>> [(s.phoneme, s.start, s.end) for s in cover([PhonemeSegment("AA", 0.1, 0.2)], 0.3)]
[('SIL', 0.0, 0.1), ('AA', 0.1, 0.2), ('SIL', 0.2, 0.3)]
"""

from __future__ import annotations

import os
import tempfile
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING

import numpy as np
import soundfile

from ..fileio import atomic_path
from ..track import PhonemeSegment, PhonemeTrack, fill_silence

if TYPE_CHECKING:
    from .lexicon import Lexicon


@dataclass(frozen=True)
class Mark:
    """An SSML ``<mark name="..."/>`` reached at ``time`` seconds into the audio."""

    name: str
    time: float


@dataclass(frozen=True)
class Synthesis:
    """What an engine produced: the timed phonemes (``track.audio`` is the WAV) and marks."""

    track: PhonemeTrack
    sample_rate: int
    marks: tuple[Mark, ...] = ()


@dataclass(frozen=True)
class Speech:
    """What an engine spoke, before it is written: 16-bit mono PCM, its timed phonemes (gaps allowed) and warnings."""

    pcm: np.ndarray
    sample_rate: int
    segments: Sequence[PhonemeSegment]
    engine: str
    transcript: str
    marks: tuple[Mark, ...] = ()
    warnings: tuple[str, ...] = ()


class SpeechEngine(ABC):
    """A text-to-speech engine: its ``name``, its voices and how it speaks."""

    name: str
    default_voice: str

    def synthesize(
        self,
        text: str,
        out_wav: str | os.PathLike[str] | None = None,
        *,
        voice: str | None = None,
        rate: float | None = None,
        pitch: float | None = None,
        volume: float | None = None,
        lexicon: Lexicon | None = None,
    ) -> Synthesis:
        """Speak ``text`` into ``out_wav`` (a temporary file when None); None keeps the engine's default.

        A word in ``lexicon`` is said as the lexicon says (an engine that cannot be told raises :class:`OptionError`);
        an engine is asked with a lexicon only when one is given.
        """
        given = {} if lexicon is None else {"lexicon": lexicon}
        speech = self.speak(text, voice or self.default_voice, rate=rate, pitch=pitch, volume=volume, **given)
        path = write_wav(output_path(out_wav, self.name), speech.pcm, speech.sample_rate)
        duration = speech.pcm.size / speech.sample_rate
        track = PhonemeTrack(cover(speech.segments, duration), duration, "tts",
                             engine=speech.engine, transcript=speech.transcript, audio=path, warnings=speech.warnings)
        return Synthesis(track, speech.sample_rate, speech.marks)

    @abstractmethod
    def speak(self, text: str, voice: str, *, rate: float | None, pitch: float | None, volume: float | None,
              lexicon: Lexicon | None = None) -> Speech:
        """The audio and timed phonemes of ``text`` in ``voice``, the words of ``lexicon`` said as it says."""

    @abstractmethod
    def voices(self) -> tuple[str, ...]:
        """The voice names :meth:`synthesize` accepts."""


_registry: dict[str, SpeechEngine] = {}


def register(engine: SpeechEngine) -> SpeechEngine:
    """Add (or replace) an engine under its ``name``."""
    _registry[engine.name] = engine
    return engine


def registered() -> Mapping[str, SpeechEngine]:
    """The engines registered so far, by name."""
    return MappingProxyType(_registry)


def output_path(out_wav: str | os.PathLike[str] | None, prefix: str) -> Path:
    """``out_wav`` as a path, or a new temporary ``.wav`` file the caller owns."""
    if out_wav is not None:
        return Path(out_wav)
    fd, name = tempfile.mkstemp(prefix=f"usdface-{prefix}-", suffix=".wav")
    os.close(fd)
    return Path(name)


def write_wav(path: Path, pcm: np.ndarray, sample_rate: int) -> Path:
    """Write 16-bit mono PCM samples to ``path`` atomically."""
    with atomic_path(path) as tmp:
        soundfile.write(tmp, np.asarray(pcm, dtype=np.int16), sample_rate, subtype="PCM_16", format="WAV")
    return path


def cover(segments: Sequence[PhonemeSegment], duration: float) -> tuple[PhonemeSegment, ...]:
    """Segments with ``SIL`` in every gap so they run exactly from 0 to ``duration``.

    Adjacent silences merge and empty segments go.
    """
    merged: list[PhonemeSegment] = []
    for segment in fill_silence([s for s in segments if s.end > s.start], duration, min_gap=0.0):
        if merged and segment.is_silence and merged[-1].is_silence:
            merged[-1] = PhonemeSegment(merged[-1].phoneme, merged[-1].start, segment.end)
        else:
            merged.append(segment)
    return tuple(merged)
