"""The text-to-speech engine interface and its registry.

An engine turns text into a WAV file plus the :class:`~usdface.track.PhonemeTrack`
of what it said, timed from the engine itself. Engines register by name;
:func:`engines` lists them and :func:`get_engine` picks one.

>>> sorted(engines())
['espeak-ng', 'flite']
>>> get_engine("espeak-ng").name
'espeak-ng'
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Protocol, runtime_checkable

import numpy as np
import soundfile

from ..errors import SpeechEngineError
from ..fileio import atomic_path
from ..track import PhonemeSegment, PhonemeTrack, fill_silence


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


@runtime_checkable
class SpeechEngine(Protocol):
    """What every text-to-speech engine offers."""

    name: str

    def synthesize(
        self,
        text: str,
        out_wav: str | os.PathLike[str] | None = None,
        *,
        voice: str | None = None,
        rate: float | None = None,
        pitch: float | None = None,
        volume: float | None = None,
    ) -> Synthesis:
        """Speak ``text`` into ``out_wav`` (a temporary file when None)."""
        ...

    def voices(self) -> tuple[str, ...]:
        """The voice names :meth:`synthesize` accepts."""
        ...


_REGISTRY: dict[str, SpeechEngine] = {}


def register(engine: SpeechEngine) -> SpeechEngine:
    """Add (or replace) an engine under its ``name``."""
    _REGISTRY[engine.name] = engine
    return engine


def engines() -> Mapping[str, SpeechEngine]:
    """The registered engines by name (the built-in ones register on first use)."""
    if not _REGISTRY:
        from .espeak import EspeakEngine
        from .flite import FliteEngine

        register(EspeakEngine())
        register(FliteEngine())
    return MappingProxyType(_REGISTRY)


def get_engine(name: str) -> SpeechEngine:
    """The engine called ``name``; :class:`SpeechEngineError` names the known ones."""
    known = engines()
    if name not in known:
        raise SpeechEngineError(f"unknown speech engine {name!r}; known: {', '.join(sorted(known))}")
    return known[name]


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
