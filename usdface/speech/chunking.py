"""Finding speech and silences in audio, and cutting long audio at silences.

Levels are measured every 10 ms (25 ms windows). A recording's *floor* is its
5th-percentile level and its *top* its 99th; frames below a quarter of the
way from floor to top (in dB) are silent. Audio whose top is below -60 dBFS,
or whose levels span less than 10 dB (steady noise or a tone), holds no
speech. Long audio is cut in the middle of its longest pause in each window
so every piece is decoded on its own and time and memory stay linear.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .audio import SAMPLE_RATE, Audio, frame_levels_db, pcm16

HOP_S = 0.01
WINDOW_S = 0.025
SILENT_TOP_DB = -60.0
MIN_RANGE_DB = 10.0
MIN_SPEECH_S = 0.1
MIN_PAUSE_S = 0.15


@dataclass(frozen=True)
class Chunk:
    """Samples ``start`` to ``end`` of a 16 kHz :class:`Audio`."""

    start: int
    end: int

    @property
    def offset(self) -> float:
        """Start time in seconds."""
        return self.start / SAMPLE_RATE

    def pcm16(self, audio: Audio) -> bytes:
        """This piece of ``audio`` as pocketsphinx input (:func:`usdface.speech.audio.pcm16`)."""
        return pcm16(audio.samples[self.start : self.end])


def _levels(audio: Audio) -> np.ndarray:
    return frame_levels_db(audio.samples, audio.sample_rate, HOP_S, WINDOW_S)


def silent_frames(audio: Audio) -> np.ndarray:
    """A boolean per 10 ms frame: True where the audio is silent."""
    levels = _levels(audio)
    floor, top = np.percentile(levels, 5), np.percentile(levels, 99)
    if top < SILENT_TOP_DB or top - floor < MIN_RANGE_DB:
        return np.ones(levels.shape, dtype=bool)
    return levels < floor + 0.25 * (top - floor)


def has_speech(audio: Audio, silent: np.ndarray | None = None) -> bool:
    """Whether at least 100 ms of the audio is above its silence level.

    ``silent`` is :func:`silent_frames` of the audio when already known.

    >>> from usdface.speech.audio import from_samples
    >>> has_speech(from_samples(np.zeros(16000, dtype=np.float32), 16000))
    False
    """
    silent = silent_frames(audio) if silent is None else silent
    return int(np.count_nonzero(~silent)) * HOP_S >= MIN_SPEECH_S


def speech_chunks(audio: Audio, max_seconds: float = 30.0, min_seconds: float = 10.0,
                  silent: np.ndarray | None = None) -> list[Chunk]:
    """Pieces of at most ``max_seconds`` covering the audio, cut inside pauses.

    Each cut is in the middle of the longest pause (at least 150 ms) between
    ``min_seconds`` and ``max_seconds`` into the piece, or at its quietest
    10 ms when there is no pause. ``silent`` is :func:`silent_frames` of the
    audio when already known.
    """
    total = audio.samples.size
    rate = audio.sample_rate
    if total <= max_seconds * rate:
        return [Chunk(0, total)]
    silent = silent_frames(audio) if silent is None else silent
    levels: np.ndarray | None = None
    per_frame = int(round(HOP_S * rate))
    chunks: list[Chunk] = []
    start_frame = 0
    last_frame = silent.size - 1
    while (last_frame - start_frame) * HOP_S > max_seconds:
        lo = start_frame + int(min_seconds / HOP_S)
        hi = start_frame + int(max_seconds / HOP_S)
        cut = _longest_pause_middle(silent, lo, hi)
        if cut is None:
            levels = _levels(audio) if levels is None else levels
            cut = lo + int(np.argmin(levels[lo:hi]))
        chunks.append(Chunk(start_frame * per_frame, cut * per_frame))
        start_frame = cut
    chunks.append(Chunk(start_frame * per_frame, total))
    return chunks


def _longest_pause_middle(silent: np.ndarray, lo: int, hi: int) -> int | None:
    """The middle frame of the longest silent run within ``[lo, hi)``, if long enough."""
    window = silent[lo:hi].astype(np.int8)
    edges = np.diff(np.concatenate(([0], window, [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    if starts.size == 0:
        return None
    lengths = ends - starts
    best = int(np.argmax(lengths))
    if lengths[best] * HOP_S < MIN_PAUSE_S:
        return None
    return lo + int((starts[best] + ends[best]) // 2)
