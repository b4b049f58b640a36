"""Forced alignment of recorded speech with its transcript.

The transcript is normalised to dictionary words; words the pocketsphinx
dictionary lacks get a G2P pronunciation. The audio's features are computed
once by pocketsphinx's own front end (:mod:`usdface.speech.features`), and
every search scores them with the pocketsphinx en-us acoustic model in numpy
(:mod:`usdface.speech.acoustic_model`, :mod:`usdface.speech.viterbi`). Long
audio is cut at pauses (:mod:`usdface.speech.chunking`); each piece takes the
transcript words it holds, found by a prefix search (any number of the
offered words, from the first), so time and memory grow linearly with the
audio; a piece that takes no words is silence. Each piece is aligned twice:
the second pass runs on features adapted to the speaker by the first
(:mod:`usdface.speech.adaptation`).

Whether the transcript matches is checked on a sample: all the audio up to
9 s, else three 3 s windows centred on the speech (at its 1/6, 1/2 and 5/6
points) are decoded by free phone recognition (a loop of the
context-independent phones). The first pass's acoustic score per frame over
exactly those frames minus recognition's, scaled down by a calibrated power
of recognition's own score per frame (:func:`match_score`: audio the
acoustic model fits badly, such as espeak-ng speech, widens the gap of a
right transcript too), below the calibrated limit means the transcript does
not match, and the result falls back to pocketsphinx's phone recognition
with a warning (for a sampled piece, or for the whole audio when the samples
together fail). Phone starts are corrected by the measured per-class bias
(:mod:`usdface.speech.calibration`), then each boundary is refined against
the audio (:mod:`usdface.speech.refine`), then the lip closures are placed
by the signal (:func:`usdface.speech.lip_closures.english_closures`).
"""

from __future__ import annotations

import functools
import logging
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .. import phonemes
from ..errors import OptionError, SpeechEngineError
from ..progress import advance, stage
from ..track import NO_STRESS, SILENCE, PhonemeSegment, PhonemeTrack
from . import adaptation, g2p, sphinx, viterbi
from . import text as text_module
from .acoustic_model import AcousticModel, load_model, one_blas_thread
from .audio import Audio, load_audio
from .calibration import calibration, corrected_times
from .chunking import HOP_S, Chunk, has_speech, silent_frames, speech_chunks
from .features import cepstra, model_features
from .lexicon import Lexicon, aligner_phones
from .lexicon import stresses as lexicon_stresses
from .lip_closures import english_closures, hop_levels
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
    aligned: tuple[sphinx.Phone, ...] | None  # timing: the second pass, on adapted features
    sampled: tuple[tuple[_Window, tuple[sphinx.Phone, ...]], ...]  # recognised phones in piece frames
    error: str = ""
    scored: tuple[sphinx.Phone, ...] = ()  # scores: the first pass, comparable with recognition's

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
        if not self.scored or not self.sampled:
            return None
        whole = self.whole_recognition
        if whole is not None:
            return sum(p.score for p in self.scored), sum(p.score for p in whole), max(self.scored[-1].end, 1)
        curve = sphinx.frame_scores(self.scored, self.frames)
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


def align(audio_path: str | os.PathLike[str], transcript: str, lexicon: Lexicon | None = None) -> PhonemeTrack:
    """Align an audio file with its transcript (falls back to recognition with a warning)."""
    return align_audio(load_audio(audio_path), transcript, lexicon=lexicon)


def align_audio(audio: Audio, transcript: str, workers: int | None = None, lexicon: Lexicon | None = None) -> PhonemeTrack:
    """Align loaded audio with its transcript; see the module docstring.

    ``workers`` processes recognise pieces whose transcript does not match
    (default: one per core); the result does not depend on it. A word in
    ``lexicon`` (English, ARPAbet) is said only as the lexicon says
    (:func:`pronunciation_lists`).
    """
    words = text_module.words(transcript)
    spoken = " ".join(words)
    silent = silent_frames(audio)
    if not has_speech(audio, silent):
        return silent_track(audio, "alignment", spoken)
    with one_blas_thread():  # the refinement too
        pieces = _decode_pieces(audio, speech_chunks(audio, silent=silent), words, silent, pronunciation_lists(words, lexicon))
        return _track(audio, pieces, words, spoken, (os.cpu_count() or 1) if workers is None else workers, lexicon)


def pronunciation_lists(words: Sequence[str], lexicon: Lexicon | None = None) -> list[tuple[tuple[str, ...], ...]]:
    """Each word's pronunciations as pocketsphinx phones: the lexicon's where it has the word, else the dictionary's or G2P's.

    >>> from usdface.speech.lexicon import parse_lexicon
    >>> pronunciation_lists(["zyxthor", "the"], parse_lexicon("ZYXTHOR  Z IH1 K S TH AO0 R"))
    [(('Z', 'IH', 'K', 'S', 'TH', 'AO', 'R'),), (('DH', 'AH'), ('DH', 'IY'))]
    """
    if lexicon is not None and not lexicon.english:
        raise OptionError(f"the English aligner takes an English (ARPAbet) lexicon, not one in {lexicon.language}")
    result = []
    for word in words:
        given = lexicon.lookup(word) if lexicon is not None else ()
        result.append(tuple(aligner_phones(p) for p in given) if given else sphinx.pronunciations(word))
    return result


def transcript_match_sums(audio: Audio, transcript: str) -> tuple[float, float, int] | None:
    """(alignment score, recognition score, frames) over the match test's sample of ``audio``; None when nothing aligns.

    :func:`align_audio` keeps the alignment when their :func:`scaled_gap`
    (at the calibrated power) is at least the calibrated ``min_match_score``.
    """
    words = text_module.words(transcript)
    silent = silent_frames(audio)
    pieces = _decode_pieces(audio, speech_chunks(audio, silent=silent), words, silent)
    sums = [s for s in (p.score_sums() for p in pieces) if s is not None]
    if not sums:
        return None
    return sum(a for a, _, _ in sums), sum(r for _, r, _ in sums), sum(f for _, _, f in sums)


def _track(audio: Audio, pieces: Sequence[_Piece], words: Sequence[str], spoken: str, workers: int,
           lexicon: Lexicon | None = None) -> PhonemeTrack:
    limit = calibration().min_match_score
    total = _total_match_score(pieces)
    failed_samples = sum(p.chunk.end - p.chunk.start for p in pieces if p.error)
    if not any(p.aligned for p in pieces) or total < limit or 2 * failed_samples > audio.samples.size:
        reason = next((p.error for p in pieces if p.error), "")
        if not reason:
            reason = (f"the transcript does not match the audio (its alignment's match score against free phone "
                      f"recognition is {total:.2f}; the limit is {limit:.2f})")
        return _recognition_fallback(audio, pieces, spoken, reason, workers)
    reference = _reference_score(pieces)
    rejected = [p for p in pieces if p.words and not _accepted(p, limit)]
    recognised = dict(zip(map(id, rejected), _recognise_whole(audio, rejected, workers)))
    segments: list[PhonemeSegment] = []
    warnings: list[str] = []
    for piece in pieces:
        if not piece.words:
            continue  # the transcript says nothing here: silence
        if id(piece) not in recognised:
            segments.extend(_aligned_segments(piece, words, reference, lexicon))
            continue
        segments.extend(recognition_segments(recognised[id(piece)], piece.chunk.offset))
        end = piece.chunk.end / audio.sample_rate
        warnings.append(f"the transcript did not match the audio from {piece.chunk.offset:.2f} s to {end:.2f} s; "
                        "phones there were recognised without it")
    refined = refine_segments(audio.samples, audio.sample_rate, finish(segments, audio))
    placed = tuple(english_closures(refined, hop_levels(audio.samples, audio.sample_rate), audio.sample_rate))
    return PhonemeTrack(placed, audio.duration, "alignment", engine_name("alignment"),
                        spoken, audio.path, tuple(warnings))


def _accepted(piece: _Piece, limit: float) -> bool:
    """Aligned, and (when sampled) scoring within the limit of free recognition."""
    if piece.aligned is None:
        return False
    score = piece.match_score
    return score is None or score >= limit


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
                   lexicon: Sequence[Sequence[Sequence[str]]] | None = None) -> list[_Piece]:
    """Each piece's alignment (the words it holds, found by a prefix search unless it is the last) and sample recognitions.

    ``lexicon`` gives each word's pronunciations (default: the dictionary's, :func:`sphinx.pronunciations`).
    """
    model = load_model()
    features = _features(audio)
    if lexicon is None:
        lexicon = [sphinx.pronunciations(word) for word in words]
    per_frame = _BYTES_PER_FRAME // 2
    frames_per_chunk = [silent[c.start // per_frame: c.end // per_frame] for c in chunks]
    speech_seconds = [float(np.count_nonzero(~f)) * HOP_S for f in frames_per_chunk]
    words_per_second = len(words) / max(sum(speech_seconds), HOP_S)
    windows = sample_windows(chunks, silent)
    loop = _phone_loop(model)
    pieces = []
    cursor = 0
    with stage(f"aligning {len(chunks)} pieces of {audio.duration:,.1f} s of audio", total=len(chunks)):
        for index, chunk in enumerate(chunks):
            piece_features = features[chunk.start // per_frame: chunk.end // per_frame]
            last = index == len(chunks) - 1
            offered = list(words[cursor:])
            if not last:
                offered = offered[: math.ceil(speech_seconds[index] * words_per_second * _WINDOW_FACTOR) + _WINDOW_MARGIN]
            found, error = _align_piece(model, piece_features, offered, lexicon[cursor: cursor + len(offered)], prefix=not last)
            taken = found.words if found else (() if not last else tuple(offered))
            if error:
                error = f"alignment failed from {chunk.offset:.2f} s: {error}"
            sampled = tuple((w, tuple(_shifted(p, w.start) for p in _recognise(model, loop, piece_features[w.start:w.end])))
                            for w in windows[index])
            piece = _Piece(chunk, tuple(taken), cursor, found.phones if found else None, sampled, error,
                           found.scored if found else ())
            log.debug("piece %d at %.2f s: %d words, match score %s", index, chunk.offset, len(taken), piece.match_score)
            pieces.append(piece)
            cursor += len(taken)
            advance(index + 1)
    return pieces


@dataclass(frozen=True)
class Alignment:
    """One piece's alignment: its phones in time, and the first pass's, whose scores compare with recognition's."""

    phones: tuple[sphinx.Phone, ...]
    scored: tuple[sphinx.Phone, ...]
    words: tuple[str, ...]


@dataclass(frozen=True)
class PieceAlignment:
    """The aligned phones of one piece of audio: ``offset`` seconds in, its words from ``first_word`` on.

    A phone's ``word_slot`` counts from the piece's first word; ``match_score``
    is the transcript match test's (None when the piece was not sampled).
    """

    offset: float
    first_word: int
    phones: tuple[sphinx.Phone, ...]
    match_score: float | None


def align_pronunciations(audio: Audio, words: Sequence[str], lexicon: Sequence[Sequence[Sequence[str]]]) -> tuple[list[PieceAlignment], str]:
    """Forced alignment of ``words`` pronounced as ``lexicon`` says, in pieces as :func:`align_audio` aligns.

    For words the dictionary does not know (another language's, written as
    English phones). No fallback: the pieces that aligned, and the first
    error ("" when none).
    """
    silent = silent_frames(audio)
    if not has_speech(audio, silent):
        return [], ""
    pieces = _decode_pieces(audio, speech_chunks(audio, silent=silent), words, silent, lexicon)
    found = [PieceAlignment(p.chunk.offset, p.first_word, p.aligned, p.match_score) for p in pieces if p.aligned]
    return found, next((p.error for p in pieces if p.error), "")


def align_phones(audio: Audio, words: Sequence[str]) -> Alignment:
    """Phone-level forced alignment of ``words`` to all of ``audio`` as one piece (no match test).

    Raises :class:`SpeechEngineError` when no alignment fits.
    """
    model = load_model()
    features = _features(audio)
    found, error = _align_piece(model, features, words, [sphinx.pronunciations(w) for w in words], prefix=False)
    if found is None:
        raise SpeechEngineError(error or "no alignment")
    return found


def recognise_phones(audio: Audio) -> list[sphinx.Phone]:
    """Free phone recognition of all of ``audio`` by the phone loop (the match test's reference)."""
    model = load_model()
    return _recognise(model, _phone_loop(model), _features(audio))


@functools.cache
def _phone_loop(model: AcousticModel) -> viterbi.Graph:
    """The match test's free recognition graph, built once per model (1.5 ms a line of a batch)."""
    return viterbi.phone_loop(model)


def _features(audio: Audio) -> np.ndarray:
    """The acoustic model's features of all of ``audio`` (its dithered 16-bit samples, as pocketsphinx reads them)."""
    return model_features(cepstra(np.frombuffer(audio.pcm16(), dtype=np.int16)))


def _align_piece(model: AcousticModel, features: np.ndarray, offered: Sequence[str], lexicon: Sequence[Sequence[Sequence[str]]],
                 prefix: bool) -> tuple[Alignment | None, str]:
    """One piece's alignment (None when it takes no words or none fits), and an error or "".

    A first pass finds the words (with ``prefix``, as many of ``offered`` as
    the audio holds) and the senone of every frame; the features are
    adapted to those (:mod:`usdface.speech.adaptation`) and a second pass
    aligns the words found on them. The first pass's scores are kept for
    comparison with free recognition: adaptation fits any transcript, a
    wrong one too.
    """
    if not offered:
        return None, ""
    with one_blas_thread():
        graph = viterbi.transcript_graph(lexicon, offered, prefix=prefix, model=model)
        scores = viterbi.state_scores(graph, features, model)
        try:
            path, _ = viterbi.search(graph, scores)
        except SpeechEngineError as exc:
            return None, str(exc)
        said = viterbi.words_said(graph, path)
        if not said:
            return None, ""
        scored = tuple(viterbi.phones_of_path(graph, path, scores))
        adapted, log_jacobian = adaptation.adapt(features, graph.senones[path], model)
        if said < len(offered):
            graph = viterbi.transcript_graph(lexicon[:said], offered[:said], model=model)
        scores = viterbi.state_scores(graph, adapted, model, offset=log_jacobian)
        path, _ = viterbi.search(graph, scores)
        return Alignment(tuple(viterbi.phones_of_path(graph, path, scores)), scored, tuple(offered[:said])), ""


def _recognise(model: AcousticModel, loop: viterbi.Graph, features: np.ndarray) -> list[sphinx.Phone]:
    """Free phone recognition of some frames (the match test's reference)."""
    if not len(features):
        return []
    with one_blas_thread():
        scores = viterbi.state_scores(loop, features, model)
        path, _ = viterbi.search(loop, scores)
        return viterbi.phones_of_path(loop, path, scores)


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


def _recognise_task(pcm: bytes) -> tuple[sphinx.Phone, ...]:
    return tuple(sphinx.recognize_phones(pcm))


def _recognise_whole(audio: Audio, pieces: Sequence[_Piece], workers: int) -> list[tuple[sphinx.Phone, ...]]:
    """Every piece's phones by pocketsphinx's phone recognition, on ``workers`` processes."""
    if not pieces:
        return []
    with sphinx.decoder_pool(min(workers, len(pieces)) if workers > 1 else 0) as pool:
        futures = [pool.submit(_recognise_task, p.chunk.pcm16(audio)) for p in pieces]
        return [f.result() for f in futures]


def _recognition_fallback(audio: Audio, pieces: Sequence[_Piece], transcript: str, reason: str, workers: int) -> PhonemeTrack:
    log.info("alignment fell back to phone recognition: %s", reason)
    segments: list[PhonemeSegment] = []
    for piece, phones in zip(pieces, _recognise_whole(audio, pieces, workers)):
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


def _aligned_segments(piece: _Piece, words: Sequence[str], default_reference: float,
                      lexicon: Lexicon | None = None) -> list[PhonemeSegment]:
    aligned = piece.aligned or ()
    scores = sphinx.frame_scores(piece.scored, max(aligned[-1].end, piece.scored[-1].end))
    whole = piece.whole_recognition
    if whole is not None:
        reference = sphinx.frame_scores(whole, max(aligned[-1].end, whole[-1].end if whole else 0))
    else:
        reference = _reference_curve(piece, max(aligned[-1].end, piece.frames), default_reference)
    stresses = _stresses(aligned, lexicon)
    cal = calibration()
    segments = []
    for phone, (start, end), stress in zip(aligned, corrected_times(aligned, "alignment", piece.chunk.offset), stresses):
        if phone.phoneme == SILENCE:
            segments.append(PhonemeSegment(SILENCE, start, end))
            continue
        gap = float(scores[phone.start:phone.end].sum() - reference[phone.start:phone.end].sum()) / max(phone.frames, 1)
        index = piece.first_word + phone.word_slot
        segments.append(PhonemeSegment(phone.phoneme, start, end, words[index], index, stress, round(cal.phone_confidence(gap), 4)))
    return segments


def _stresses(aligned: Sequence[sphinx.Phone], lexicon: Lexicon | None = None) -> list[int]:
    """Stress for each aligned phone, from the pronunciation the aligner chose (the lexicon's first)."""
    stresses = [NO_STRESS] * len(aligned)
    start = 0
    while start < len(aligned):
        slot = aligned[start].word_slot
        stop = start
        while stop < len(aligned) and aligned[stop].word_slot == slot:
            stop += 1
        if slot >= 0:
            said = [p.phoneme for p in aligned[start:stop]]
            stresses[start:stop] = _word_stress(aligned[start].word, said, lexicon)
        start = stop
    return stresses


def _word_stress(word: str, said: list[str], lexicon: Lexicon | None = None) -> list[int]:
    given = lexicon.lookup(word) if lexicon is not None else ()
    candidates = [_spelt_stresses(p) for p in given] or list(g2p.cmu_pronunciations(word))
    if not candidates:
        candidates = [g2p.pronounce(word)]
    for pronunciation in candidates:
        if [p for p, _ in pronunciation] == said:
            return [s for _, s in pronunciation]
    return [phonemes.default_stress(p) for p in said]


def _spelt_stresses(pronunciation: tuple[str, ...]) -> g2p.Pronunciation:
    """A lexicon pronunciation's (phone, stress) as the aligner spells it (YU as Y UW, each taking its stress)."""
    return tuple((phone, stress if phonemes.is_vowel(phone) else NO_STRESS)
                 for base, stress in lexicon_stresses(pronunciation)
                 for phone in aligner_phones((base,)))
