"""Forced alignment of recorded speech with its transcript (pocketsphinx 5).

The transcript is normalised to dictionary words; words the pocketsphinx
dictionary lacks get a G2P pronunciation. Long audio is cut at pauses
(:mod:`usdface.speech.chunking`); each piece takes the transcript words it
holds, found with a prefix grammar, and is aligned on its own, so time and
memory grow linearly with the audio; a piece that takes no words is silence.

Every piece is also decoded by free phone recognition. The alignment's
acoustic score per frame, minus recognition's, tells whether the transcript
matches: far below the calibrated gap means it does not, and the result
falls back to recognition with a warning (for one piece, or for the whole
audio when the pieces together fail). Phone starts are corrected by the
measured per-class bias (:mod:`usdface.speech.calibration`).
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .. import phonemes
from ..errors import SpeechEngineError
from ..track import NO_STRESS, SILENCE, PhonemeSegment, PhonemeTrack
from . import g2p, sphinx
from . import text as text_module
from .audio import Audio, load_audio
from .calibration import calibration, corrected_times
from .chunking import HOP_S, Chunk, has_speech, silent_frames, speech_chunks
from .recognize import engine_name, finish, recognition_segments, silent_track

log = logging.getLogger(__name__)

# Transcript words offered to one piece of long audio: the expected count
# (from the speaking rate) times this, plus a margin.
_WINDOW_FACTOR = 1.5
_WINDOW_MARGIN = 10


@dataclass(frozen=True)
class _Piece:
    """One decoded piece of audio: its recognised phones and, if any, its alignment."""

    chunk: Chunk
    recognised: tuple[sphinx.Phone, ...]
    words: tuple[str, ...]
    first_word: int
    aligned: tuple[sphinx.Phone, ...] | None
    score_gap: float | None
    error: str = ""


def align(audio_path: str | os.PathLike[str], transcript: str) -> PhonemeTrack:
    """Align an audio file with its transcript (falls back to recognition with a warning)."""
    return align_audio(load_audio(audio_path), transcript)


def align_audio(audio: Audio, transcript: str) -> PhonemeTrack:
    """Align loaded audio with its transcript; see the module docstring."""
    words = text_module.words(transcript)
    spoken = " ".join(words)
    silent = silent_frames(audio)
    if not has_speech(audio, silent):
        return silent_track(audio, "alignment", spoken)
    sphinx.ensure_pronunciations(words)
    pieces = _decode_pieces(audio, words, silent)
    limit = calibration().min_score_gap
    aligned = [p for p in pieces if p.aligned is not None]
    total_gap = _mean_gap(aligned)
    failed_samples = sum(p.chunk.end - p.chunk.start for p in pieces if p.error)
    if not aligned or total_gap < limit or 2 * failed_samples > audio.samples.size:
        reason = next((p.error for p in pieces if p.error), "")
        if not reason:
            reason = (f"the transcript does not match the audio (its alignment scores {-total_gap:.1f} per frame "
                      f"below free phone recognition; the limit is {-limit:.1f})")
        return _recognition_fallback(audio, pieces, spoken, reason)
    segments: list[PhonemeSegment] = []
    warnings: list[str] = []
    for piece in pieces:
        if not piece.words:
            continue  # the transcript says nothing here: silence
        if piece.aligned is not None and piece.score_gap is not None and piece.score_gap >= limit:
            segments.extend(_aligned_segments(piece, words))
            continue
        segments.extend(recognition_segments(piece.recognised, piece.chunk.offset))
        end = piece.chunk.end / audio.sample_rate
        warnings.append(f"the transcript did not match the audio from {piece.chunk.offset:.2f} s to {end:.2f} s; "
                        "phones there were recognised without it")
    return PhonemeTrack(finish(segments, audio), audio.duration, "alignment", engine_name("alignment"),
                        spoken, audio.path, tuple(warnings))


def _decode_pieces(audio: Audio, words: Sequence[str], silent: np.ndarray) -> list[_Piece]:
    chunks = speech_chunks(audio, silent=silent)
    frames_per_chunk = [silent[int(c.start / audio.sample_rate / HOP_S): int(c.end / audio.sample_rate / HOP_S)] for c in chunks]
    speech_seconds = [float(np.count_nonzero(~f)) * HOP_S for f in frames_per_chunk]
    words_per_second = len(words) / max(sum(speech_seconds), HOP_S)
    pieces: list[_Piece] = []
    cursor = 0
    for index, chunk in enumerate(chunks):
        pcm = chunk.pcm16(audio)
        recognised = tuple(sphinx.recognize_phones(pcm))
        remaining = words[cursor:]
        if index == len(chunks) - 1:
            taken = list(remaining)
        else:
            window = math.ceil(speech_seconds[index] * words_per_second * _WINDOW_FACTOR) + _WINDOW_MARGIN
            taken = list(remaining[: sphinx.count_prefix_words(pcm, remaining[:window])])
        aligned, gap, error = None, None, ""
        if taken:
            try:
                aligned = tuple(sphinx.align_phones(pcm, taken))
                gap = score_gap(aligned, recognised)
            except SpeechEngineError as exc:
                error = f"alignment failed from {chunk.offset:.2f} s: {exc}"
        log.debug("piece %d at %.2f s: %d words, score gap %s", index, chunk.offset, len(taken), gap)
        pieces.append(_Piece(chunk, recognised, tuple(taken), cursor, aligned, gap, error))
        cursor += len(taken)
    return pieces


def score_gap(aligned: Sequence[sphinx.Phone], recognised: Sequence[sphinx.Phone]) -> float:
    """Acoustic score per frame of an alignment minus that of free recognition of the same audio."""
    frames = max(aligned[-1].end if aligned else 0, 1)
    return (sum(p.score for p in aligned) - sum(p.score for p in recognised)) / frames


def _mean_gap(pieces: Sequence[_Piece]) -> float:
    frames = sum(p.aligned[-1].end for p in pieces if p.aligned)
    if not frames:
        return -math.inf
    return sum((p.score_gap or 0.0) * p.aligned[-1].end for p in pieces if p.aligned) / frames


def _recognition_fallback(audio: Audio, pieces: Sequence[_Piece], transcript: str, reason: str) -> PhonemeTrack:
    log.info("alignment fell back to phone recognition: %s", reason)
    segments: list[PhonemeSegment] = []
    for piece in pieces:
        segments.extend(recognition_segments(piece.recognised, piece.chunk.offset))
    warning = f"{reason}; phones were recognised without the transcript"
    return PhonemeTrack(finish(segments, audio), audio.duration, "recognition", engine_name("allphone"),
                        transcript, audio.path, (warning,))


def _aligned_segments(piece: _Piece, words: Sequence[str]) -> list[PhonemeSegment]:
    aligned = piece.aligned or ()
    reference = sphinx.frame_scores(piece.recognised, max(aligned[-1].end, piece.recognised[-1].end if piece.recognised else 0))
    stresses = _stresses(aligned)
    cal = calibration()
    segments = []
    for phone, (start, end), stress in zip(aligned, corrected_times(aligned, "alignment", piece.chunk.offset), stresses):
        if phone.phoneme == SILENCE:
            segments.append(PhonemeSegment(SILENCE, start, end))
            continue
        gap = (phone.score - float(reference[phone.start:phone.end].sum())) / max(phone.frames, 1)
        index = piece.first_word + phone.word_slot
        segments.append(PhonemeSegment(phone.phoneme, start, end, words[index], index, stress, round(cal.phone_confidence(gap), 4)))
    return segments


def _stresses(aligned: Sequence[sphinx.Phone]) -> list[int]:
    """Stress for each aligned phone, from the pronunciation the aligner chose."""
    stresses = [NO_STRESS] * len(aligned)
    start = 0
    while start < len(aligned):
        slot = aligned[start].word_slot
        stop = start
        while stop < len(aligned) and aligned[stop].word_slot == slot:
            stop += 1
        if slot >= 0:
            said = [p.phoneme for p in aligned[start:stop]]
            stresses[start:stop] = _word_stress(aligned[start].word, said)
        start = stop
    return stresses


def _word_stress(word: str, said: list[str]) -> list[int]:
    candidates = list(g2p.cmu_pronunciations(word))
    if not candidates:
        candidates = [g2p.pronounce(word)]
    for pronunciation in candidates:
        if [p for p, _ in pronunciation] == said:
            return [s for _, s in pronunciation]
    return [phonemes.default_stress(p) for p in said]
