"""Forced alignment of recorded speech with its transcript (pocketsphinx 5).

The transcript is normalised to dictionary words; words the pocketsphinx
dictionary lacks get a G2P pronunciation. Long audio is cut at pauses
(:mod:`usdface.speech.chunking`); each piece takes the transcript words it
holds, found with a prefix grammar, and is aligned on its own, so time and
memory grow linearly with the audio; a piece that takes no words is silence.
The prefix passes run one after another in this process (each piece starts
where the last one stopped), which then aligns the last piece; the other
pieces' alignments and the sample's recognitions run on a pool of one
process per core, each decode from the cepstral mean its prefix pass left,
so the result is the same however many cores decode.

Whether the transcript matches is checked on a sample: all the audio up to
9 s, else three 3 s windows centred on the speech (at its 1/6, 1/2 and 5/6
points) are decoded by free phone recognition (the costliest decode per
second of audio, so the sample is kept small). The alignment's acoustic
score per frame over exactly those frames minus recognition's, scaled down
by a calibrated power of recognition's own score per frame
(:func:`match_score`: audio the acoustic model fits badly, such as espeak-ng
speech, widens the gap of a right transcript too), below the calibrated
limit means the transcript does not match, and the result falls back to
recognition with a warning (for a sampled piece, or for the whole audio when
the samples together fail). Phone starts are corrected by the measured
per-class bias (:mod:`usdface.speech.calibration`), then each boundary is
refined against the audio (:mod:`usdface.speech.refine`).
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Sequence
from concurrent.futures import Executor, Future
from dataclasses import dataclass

import numpy as np

from .. import phonemes
from ..errors import SpeechEngineError
from ..progress import advance, stage
from ..track import NO_STRESS, SILENCE, PhonemeSegment, PhonemeTrack
from . import g2p, sphinx
from . import text as text_module
from .audio import Audio, load_audio
from .calibration import calibration, corrected_times
from .chunking import HOP_S, Chunk, has_speech, silent_frames, speech_chunks
from .recognize import engine_name, finish, recognition_segments, silent_track
from .refine import refine_segments

log = logging.getLogger(__name__)

# Transcript words offered to one piece of long audio: the expected count
# (from the speaking rate) times this, plus a margin.
_WINDOW_FACTOR = 1.5
_WINDOW_MARGIN = 10
# The transcript match test decodes at most this much audio by free recognition.
SAMPLE_S = 9.0
SAMPLE_WINDOWS = 3
_BYTES_PER_FRAME = 2 * 160  # 16-bit samples, 10 ms at 16 kHz
_INLINE = sphinx.InlineExecutor()


@dataclass(frozen=True)
class _Window:
    """Frames ``start`` to ``end`` of one piece, recognised for the match test."""

    start: int
    end: int


@dataclass(frozen=True)
class _Piece:
    """One decoded piece of audio: its alignment, if any, and its recognised sample windows."""

    chunk: Chunk
    words: tuple[str, ...]
    first_word: int
    aligned: tuple[sphinx.Phone, ...] | None
    sampled: tuple[tuple[_Window, tuple[sphinx.Phone, ...]], ...]  # recognised phones in piece frames
    error: str = ""

    @property
    def frames(self) -> int:
        return (self.chunk.end - self.chunk.start) // (_BYTES_PER_FRAME // 2)

    @property
    def whole_recognition(self) -> tuple[sphinx.Phone, ...] | None:
        """The piece's recognised phones when its sample covers all of it."""
        if len(self.sampled) == 1 and self.sampled[0][0] == _Window(0, self.frames):
            return self.sampled[0][1]
        return None

    def score_sums(self) -> tuple[float, float, int] | None:
        """(alignment score, recognition score, frames) over the sampled frames; None when unsampled or unaligned."""
        if not self.aligned or not self.sampled:
            return None
        whole = self.whole_recognition
        if whole is not None:
            return sum(p.score for p in self.aligned), sum(p.score for p in whole), max(self.aligned[-1].end, 1)
        curve = sphinx.frame_scores(self.aligned, self.frames)
        aligned, recognised, frames = 0.0, 0.0, 0
        for window, phones in self.sampled:
            aligned += float(curve[window.start:window.end].sum())
            recognised += sum(p.score for p in phones)
            frames += window.end - window.start
        return aligned, recognised, max(frames, 1)

    @property
    def match_score(self) -> float | None:
        sums = self.score_sums()
        return None if sums is None else _match_score(*sums)


def align(audio_path: str | os.PathLike[str], transcript: str) -> PhonemeTrack:
    """Align an audio file with its transcript (falls back to recognition with a warning)."""
    return align_audio(load_audio(audio_path), transcript)


def align_audio(audio: Audio, transcript: str, workers: int | None = None) -> PhonemeTrack:
    """Align loaded audio with its transcript; see the module docstring.

    ``workers`` processes decode the pieces of long audio (default: one per
    core); the result does not depend on it.
    """
    words = text_module.words(transcript)
    spoken = " ".join(words)
    silent = silent_frames(audio)
    if not has_speech(audio, silent):
        return silent_track(audio, "alignment", spoken)
    sphinx.ensure_pronunciations(words)
    chunks = speech_chunks(audio, silent=silent)
    workers = (os.cpu_count() or 1) if workers is None else workers
    with sphinx.decoder_pool(_processes(workers, chunks, silent), words) as pool:
        pieces = _decode_pieces(audio, chunks, words, silent, pool)
        return _track(audio, pieces, words, spoken, pool)


def _processes(workers: int, chunks: Sequence[Chunk], silent: np.ndarray) -> int:
    """Worker processes for ``workers`` cores: none when serial, else one per pool task up to ``workers``.

    The pool takes each piece's alignment but the last one's (this process
    aligns that) and every sample window's recognition, so even one piece is
    aligned here while a worker recognises it.
    """
    if workers <= 1:
        return 0
    return min(workers, len(chunks) - 1 + sum(len(w) for w in sample_windows(chunks, silent)))


def transcript_match_sums(audio: Audio, transcript: str, workers: int = 1) -> tuple[float, float, int] | None:
    """(alignment score, recognition score, frames) over the match test's sample of ``audio``; None when nothing aligns.

    :func:`align_audio` keeps the alignment when their :func:`scaled_gap`
    (at the calibrated power) is at least the calibrated ``min_match_score``.
    """
    words = text_module.words(transcript)
    silent = silent_frames(audio)
    sphinx.ensure_pronunciations(words)
    chunks = speech_chunks(audio, silent=silent)
    with sphinx.decoder_pool(_processes(workers, chunks, silent), words) as pool:
        pieces = _decode_pieces(audio, chunks, words, silent, pool)
    sums = [s for s in (p.score_sums() for p in pieces) if s is not None]
    if not sums:
        return None
    return sum(a for a, _, _ in sums), sum(r for _, r, _ in sums), sum(f for _, _, f in sums)


def _track(audio: Audio, pieces: Sequence[_Piece], words: Sequence[str], spoken: str, pool: Executor) -> PhonemeTrack:
    limit = calibration().min_match_score
    total = _total_match_score(pieces)
    failed_samples = sum(p.chunk.end - p.chunk.start for p in pieces if p.error)
    if not any(p.aligned for p in pieces) or total < limit or 2 * failed_samples > audio.samples.size:
        reason = next((p.error for p in pieces if p.error), "")
        if not reason:
            reason = (f"the transcript does not match the audio (its alignment's match score against free phone "
                      f"recognition is {total:.1f}; the limit is {limit:.1f})")
        return _recognition_fallback(audio, pieces, spoken, reason, pool)
    reference = _reference_score(pieces)
    rejected = [p for p in pieces if p.words and not _accepted(p, limit)]
    recognised = dict(zip(map(id, rejected), _recognise_whole(audio, rejected, pool)))
    segments: list[PhonemeSegment] = []
    warnings: list[str] = []
    for piece in pieces:
        if not piece.words:
            continue  # the transcript says nothing here: silence
        if id(piece) not in recognised:
            segments.extend(_aligned_segments(piece, words, reference))
            continue
        segments.extend(recognition_segments(recognised[id(piece)], piece.chunk.offset))
        end = piece.chunk.end / audio.sample_rate
        warnings.append(f"the transcript did not match the audio from {piece.chunk.offset:.2f} s to {end:.2f} s; "
                        "phones there were recognised without it")
    refined = refine_segments(audio.samples, audio.sample_rate, finish(segments, audio))
    return PhonemeTrack(refined, audio.duration, "alignment", engine_name("alignment"),
                        spoken, audio.path, tuple(warnings))


def _accepted(piece: _Piece, limit: float) -> bool:
    """Aligned, and (when sampled) scoring within the limit of free recognition."""
    if piece.aligned is None:
        return False
    score = piece.match_score
    return score is None or score >= limit


def _align_task(pcm: bytes, words: tuple[str, ...], cmn: str) -> tuple[tuple[sphinx.Phone, ...] | None, str]:
    try:
        return tuple(sphinx.align_phones(pcm, words, cmn)), ""
    except SpeechEngineError as exc:
        return None, str(exc)


def _recognise_task(pcm: bytes) -> tuple[sphinx.Phone, ...]:
    return tuple(sphinx.recognize_phones(pcm))


def sample_windows(chunks: Sequence[Chunk], silent: np.ndarray) -> list[list[_Window]]:
    """For each piece, the windows the match test recognises (see the module docstring)."""
    per_frame = _BYTES_PER_FRAME // 2
    bounds = [(c.start // per_frame, (c.end - c.start) // per_frame) for c in chunks]
    windows: list[list[_Window]] = [[] for _ in chunks]
    if sum(frames for _, frames in bounds) * HOP_S <= SAMPLE_S:
        return [[_Window(0, frames)] for _, frames in bounds]
    speech = np.flatnonzero(~silent)
    width = int(round(SAMPLE_S / SAMPLE_WINDOWS / HOP_S))
    for k in range(SAMPLE_WINDOWS):
        centre = int(speech[int((k + 0.5) / SAMPLE_WINDOWS * (speech.size - 1))])
        index = max(i for i, (first, _) in enumerate(bounds) if first <= centre)
        first, frames = bounds[index]
        start = min(max(centre - first - width // 2, 0), max(frames - width, 0))
        windows[index].append(_Window(start, min(start + width, frames)))
    return windows


def _decode_pieces(audio: Audio, chunks: Sequence[Chunk], words: Sequence[str], silent: np.ndarray,
                   pool: Executor) -> list[_Piece]:
    frames_per_chunk = [silent[int(c.start / audio.sample_rate / HOP_S): int(c.end / audio.sample_rate / HOP_S)] for c in chunks]
    speech_seconds = [float(np.count_nonzero(~f)) * HOP_S for f in frames_per_chunk]
    words_per_second = len(words) / max(sum(speech_seconds), HOP_S)
    windows = sample_windows(chunks, silent)
    pending: list[tuple[Chunk, tuple[str, ...], int, Future | None, list[tuple[_Window, Future]]]] = []
    cursor = 0
    cmn = sphinx.initial_cepstral_mean()
    for index, chunk in enumerate(chunks):
        pcm = chunk.pcm16(audio)
        remaining = words[cursor:]
        align_cmn = cmn
        if index == len(chunks) - 1:
            taken = tuple(remaining)
        else:
            window = math.ceil(speech_seconds[index] * words_per_second * _WINDOW_FACTOR) + _WINDOW_MARGIN
            taken = tuple(remaining[: sphinx.count_prefix_words(pcm, remaining[:window], cmn)])
            cmn = align_cmn = sphinx.cepstral_mean()  # read before any inline task moves it
        recognitions = [(w, pool.submit(_recognise_task, _window_pcm(pcm, w))) for w in windows[index]]
        # the last piece is aligned here, beside the pool's queue, as soon as its words are known
        aligner = _INLINE if index == len(chunks) - 1 else pool
        alignment = aligner.submit(_align_task, pcm, taken, align_cmn) if taken else None
        pending.append((chunk, taken, cursor, alignment, recognitions))
        cursor += len(taken)
    pieces = []
    with stage(f"aligning {len(pending)} pieces of {audio.duration:,.1f} s of audio", total=len(pending)):
        for index, entry in enumerate(pending):
            pieces.append(_piece(index, *entry))
            advance(index + 1)
    return pieces


def _piece(index: int, chunk: Chunk, taken: tuple[str, ...], first_word: int, alignment: Future | None,
           recognitions: list[tuple[_Window, Future]]) -> _Piece:
    """One decoded piece, once its alignment and recognitions are done."""
    aligned, error = alignment.result() if alignment is not None else (None, "")
    if error:
        error = f"alignment failed from {chunk.offset:.2f} s: {error}"
    sampled = tuple((w, tuple(_shifted(p, w.start) for p in future.result())) for w, future in recognitions)
    piece = _Piece(chunk, taken, first_word, aligned, sampled, error)
    log.debug("piece %d at %.2f s: %d words, match score %s", index, chunk.offset, len(taken), piece.match_score)
    return piece


def _window_pcm(pcm: bytes, window: _Window) -> bytes:
    """The window's part of a piece's PCM (to the very end for a window that reaches the last frame)."""
    last = window.end * _BYTES_PER_FRAME
    return pcm[window.start * _BYTES_PER_FRAME: last if last + _BYTES_PER_FRAME <= len(pcm) else None]


def _shifted(phone: sphinx.Phone, frames: int) -> sphinx.Phone:
    if not frames:
        return phone
    return sphinx.Phone(phone.phoneme, phone.start + frames, phone.end + frames, phone.score)


def score_gap(aligned: Sequence[sphinx.Phone], recognised: Sequence[sphinx.Phone]) -> float:
    """Acoustic score per frame of an alignment minus that of free recognition of the same audio."""
    frames = max(aligned[-1].end if aligned else 0, 1)
    return (sum(p.score for p in aligned) - sum(p.score for p in recognised)) / frames


def match_score(aligned: Sequence[sphinx.Phone], recognised: Sequence[sphinx.Phone]) -> float:
    """How well an alignment scores against free recognition of the same audio (0 = as well; lower is worse).

    The score gap per frame, divided by recognition's own score per frame
    (its magnitude, at least 1) to the calibrated power.

    >>> power = calibration().recognition_scale_power
    >>> match_score([sphinx.Phone("AA", 0, 10, -300.0)], [sphinx.Phone("AA", 0, 10, -100.0)]) == -20 / 10 ** power
    True
    """
    frames = max(aligned[-1].end if aligned else 0, 1)
    return _match_score(sum(p.score for p in aligned), sum(p.score for p in recognised), frames)


def scaled_gap(aligned: float, recognised: float, frames: int, power: float) -> float:
    """Score gap per frame over ``frames`` divided by recognition's score per frame (magnitude, at least 1) to ``power``.

    >>> scaled_gap(-3000.0, -1600.0, 100, 0.5)
    -3.5
    """
    return (aligned - recognised) / frames / max(-recognised / frames, 1.0) ** power


def _match_score(aligned: float, recognised: float, frames: int) -> float:
    return scaled_gap(aligned, recognised, frames, calibration().recognition_scale_power)


def _total_match_score(pieces: Sequence[_Piece]) -> float:
    sums = [s for s in (p.score_sums() for p in pieces) if s is not None]
    if not sums:
        return -math.inf
    return _match_score(sum(a for a, _, _ in sums), sum(r for _, r, _ in sums), sum(f for _, _, f in sums))


def _reference_score(pieces: Sequence[_Piece]) -> float:
    """Free recognition's mean score per frame over the sample: the reference where nothing was recognised."""
    total = sum(p.score for piece in pieces for _, phones in piece.sampled for p in phones)
    frames = sum(w.end - w.start for piece in pieces for w, _ in piece.sampled)
    return total / max(frames, 1)


def _recognise_whole(audio: Audio, pieces: Sequence[_Piece], pool: Executor) -> list[tuple[sphinx.Phone, ...]]:
    """Every piece's phones by free recognition (reusing a sample that covers the whole piece)."""
    futures = [None if p.whole_recognition is not None else pool.submit(_recognise_task, p.chunk.pcm16(audio)) for p in pieces]
    return [p.whole_recognition if f is None else f.result() for p, f in zip(pieces, futures)]  # type: ignore[misc]


def _recognition_fallback(audio: Audio, pieces: Sequence[_Piece], transcript: str, reason: str, pool: Executor) -> PhonemeTrack:
    log.info("alignment fell back to phone recognition: %s", reason)
    segments: list[PhonemeSegment] = []
    for piece, phones in zip(pieces, _recognise_whole(audio, pieces, pool)):
        segments.extend(recognition_segments(phones, piece.chunk.offset))
    warning = f"{reason}; phones were recognised without the transcript"
    return PhonemeTrack(finish(segments, audio), audio.duration, "recognition", engine_name("allphone"),
                        transcript, audio.path, (warning,))


def _reference_curve(piece: _Piece, frames: int, default: float) -> np.ndarray:
    """Free recognition's score per frame over the piece: recognised where sampled, else ``default``."""
    curve = np.full(frames, default, dtype=np.float64)
    for window, phones in piece.sampled:
        curve[window.start:min(window.end, frames)] = sphinx.frame_scores(phones, frames)[window.start:window.end]
    return curve


def _aligned_segments(piece: _Piece, words: Sequence[str], default_reference: float) -> list[PhonemeSegment]:
    aligned = piece.aligned or ()
    whole = piece.whole_recognition
    if whole is not None:
        reference = sphinx.frame_scores(whole, max(aligned[-1].end, whole[-1].end if whole else 0))
    else:
        reference = _reference_curve(piece, max(aligned[-1].end, piece.frames), default_reference)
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
