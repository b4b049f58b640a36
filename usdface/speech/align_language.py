"""Recorded speech in a language other than English: alignment with a transcript, phone classes without one.

There is no acoustic model of the language, but espeak-ng speaks it: it
turns the transcript into the language's IPA phones, word by word
(:func:`render`). With a transcript, each IPA phone is written as the
English phones nearest it by its features (:func:`usdface.ipa.english_phones`)
and pocketsphinx's English acoustic model force-aligns those pronunciations
to the recording (:func:`english_model_segments`, the pieces and the English
start calibration of :func:`usdface.speech.align.align_audio`); the
English-fitted acoustic refinement (:func:`usdface.speech.refine.refine_segments`)
then moves each boundary to the change in the audio that marks it; a
stop after a pause starts at its release (:func:`stop_releases`); an m
that opens into a vowel or approximant ends at the strongest rise of the level from its
murmur, up to :data:`MURMUR_WINDOW_S` later (:func:`murmur_releases`); and
each lip closure's end moves by a few milliseconds for its class (nasal,
voiced or voiceless stop) and what it runs into (a rounded phone, another
vowel or approximant, a consonant, a pause: :func:`bilabial_releases`). The
window and those shifts are the only values fitted on the benchmark's
languages. This is
the default (``method="english_model"``) because it measures best on every
held-out language of ``benchmarks/bench_languages.py``.

Where the English model fails (a piece it cannot align), the rendering
itself is warped onto the recording (``method="warp"``): espeak-ng's
rendering of the transcript, whose IPA phone times are exact, is aligned to
the recording by dynamic time warping (DTW) of their cepstra
(:func:`warp`): each rendered phone's start maps through the warp path onto
the recording. Two things make the warp hold on a real recording:

- the rendering's pauses, and the near-silence of its voiceless stops'
  closures, become one *template* row each: the mean features of the
  recording's own quietest frames, so silence matches silence whatever the
  room and the noise;
- between any two words (where the rendering runs on) the warp may pass
  through one optional template row, so a pause the speaker makes is a
  pause in the track, and skipping it costs nothing.

In the rendering, a voiceless stop after a phone starts at its closure,
not at its release (where espeak-ng's phoneme event puts it): the lips
close then (after a pause it starts at its release, as in the track).
Long audio is warped coarse first (frames averaged :data:`COARSE` at a
time, or more, so the coarse matrix stays under :data:`COARSE_CELLS`) and
then at 10 ms in a band of :data:`BAND_FRAMES` around the coarse path, so
time and memory grow linearly with the audio.

Without a transcript, free recognition over a loop of the English acoustic
model's context-independent phones gives the phones (:func:`recognize_in`),
written as the IPA phones of the English phonemes recognised: enough for
the Madsen-4 classes (closed, oval, FV, other), not for the language's own
phones. The loop's phones carry no English phone language model (it would
favour English sequences); each phone entered costs the loop's insertion
penalty less a bias for its Madsen-4 class (:data:`RECOGNITION_BIAS`), so
the rarer classes, the lip closures first, are not swallowed by the many
phones of ``other``; phones start :data:`RECOGNITION_DELAY_S` after the
frame that enters them. pocketsphinx's own allphone search over triphones
with its English phone language model
(:func:`usdface.speech.recognize.recognize_audio`) remains as
``method="allphone"``.

The measured approaches and their held-out numbers are in
``benchmarks/bench_languages.py`` and ``benchmarks/README.md``.
"""

from __future__ import annotations

import functools
import logging
import math
import tomllib
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .. import ipa, phonemes
from ..errors import TextError
from ..track import SILENCE, PhonemeSegment, PhonemeTrack
from . import espeak
from . import text as text_module
from . import viterbi as viterbi_module
from .audio import SAMPLE_RATE, Audio, frame_levels_db, from_samples
from .chunking import has_speech, silent_frames, speech_chunks
from .features import cepstra, model_features
from .recognize import engine_name, finish, recognize_audio, silent_track

log = logging.getLogger(__name__)

FPS = 100
# Hops of 2.5 ms more than this many dB below the rendering's loudest (99th
# percentile) hop are silence: a voiceless stop's closure, walked back from
# its release over such hops, starts where they start.
CLOSURE_BELOW_DB = 35.0
CLOSURE_HOP_S = 0.0025
MAX_CLOSURE_S = 0.2
# The coarse warp averages at least this many frames per row and column, more
# when the coarse cost matrix would exceed COARSE_CELLS.
COARSE = 4
COARSE_CELLS = 4_000_000
BAND_FRAMES = 30  # the fine warp's half width around the coarse path (frames)
QUIET_SHARE = 0.1  # the recording's quietest share of frames makes the silence template
DATA_FILE = Path(__file__).resolve().parent / "data" / "align_language.toml"
# The fitted values, with how they were fitted and held out (data/align_language.toml).
_FITTED = tomllib.loads(DATA_FILE.read_text(encoding="utf-8"))
# A bilabial closure (its release_class) running into a phone (its
# release_context) ends this much later (earlier where negative):
# :func:`bilabial_releases`.
BILABIAL_RELEASE_S: dict[tuple[str, str], float] = {
    (closure, context): float(seconds)
    for closure, contexts in _FITTED["bilabial_release_s"].items() for context, seconds in contexts.items()
}
# A bilabial nasal's end, where its murmur opens into the next phone, moves to
# the strongest rise of the level up to this much later (:func:`murmur_releases`).
MURMUR_WINDOW_S = float(_FITTED["murmur"]["window_s"])
MURMUR_HOP_S = 0.0025  # the level's hop, and its Hann window of 10 ms
MURMUR_SPAN = 4  # the rise: the mean level of this many hops after less that of as many before
# Recognition without a transcript (:func:`recognize_in`): the log penalty of
# each phone the loop enters (that of usdface.speech.viterbi's phone loop),
# raised by the bias of the phone's Madsen-4 class and, for M, by its own on
# top (:func:`class_loop`), and how much later than its frames a phone starts.
RECOGNITION_PENALTY = float(_FITTED["recognition"]["penalty"])
RECOGNITION_BIAS: dict[str, float] = {name: float(value) for name, value in _FITTED["recognition"]["bias"].items()}
RECOGNITION_DELAY_S = float(_FITTED["recognition"]["delay_s"])


@dataclass(frozen=True)
class Rendering:
    """espeak-ng's rendering of a transcript: 16 kHz samples and its timed IPA phones (closures included)."""

    samples: np.ndarray
    segments: tuple[PhonemeSegment, ...]
    engine: str
    spoken: str


def phonemes_for_audio_in(audio: Audio, transcript: str | None, language: str) -> PhonemeTrack:
    """The phones of ``audio`` in ``language`` (not English): aligned with ``transcript``, else recognised."""
    if transcript is None:
        return recognize_in(audio, language)
    return align_in(audio, transcript, language)


def recognize_in(audio: Audio, language: str, method: str = "phone_loop",
                 bias: Mapping[str, float] = RECOGNITION_BIAS, delay_s: float = RECOGNITION_DELAY_S) -> PhonemeTrack:
    """Phone recognition without a transcript: English phones, written as IPA (see the module docstring).

    ``method`` is ``"phone_loop"`` (:func:`phone_loop_segments`, with
    ``bias`` and ``delay_s``) or ``"allphone"``
    (pocketsphinx's allphone search, :func:`usdface.speech.recognize.recognize_audio`).
    """
    if method == "allphone":
        track = recognize_audio(audio)
        named = tuple(s if s.is_silence else replace(s, phoneme=english_as_ipa(s.phoneme)) for s in track.segments)
        return replace(track, segments=named, language=language)
    if method != "phone_loop":
        raise ValueError(f"unknown recognition method {method!r}")
    silent = silent_frames(audio)
    if not has_speech(audio, silent):
        return replace(silent_track(audio, "recognition"), language=language)
    segments = phone_loop_segments(phone_loop_pieces(audio, silent), bias, delay_s)
    return PhonemeTrack(finish(segments, audio), audio.duration, "recognition", engine_name("phone loop"), "", audio.path,
                        language=language)


def phone_loop_pieces(audio: Audio, silent: np.ndarray | None = None) -> Iterator[tuple[int, np.ndarray]]:
    """Each piece of ``audio`` (:func:`usdface.speech.chunking.speech_chunks`): its first frame and its scores under :func:`class_loop`.

    The scores are the (frames, states) log likelihoods of the loop's states,
    in the same order whatever its biases. The features are the model's of
    the whole audio (its cepstral mean removed), as the aligner computes them.
    """
    from .acoustic_model import load_model

    model = load_model()
    senones = class_loop().senones
    features = model_features(cepstra(np.frombuffer(audio.pcm16(), dtype=np.int16)))
    per_frame = SAMPLE_RATE // FPS
    for chunk in speech_chunks(audio, silent=silent):
        frames = features[chunk.start // per_frame: chunk.end // per_frame]
        if len(frames):
            yield chunk.start // per_frame, model.senone_scores(frames, senones)


def phone_loop_segments(pieces: Iterable[tuple[int, np.ndarray]], bias: Mapping[str, float] = RECOGNITION_BIAS,
                        delay_s: float = RECOGNITION_DELAY_S) -> list[PhonemeSegment]:
    """The phones of :func:`phone_loop_pieces` by the search over :func:`class_loop` with ``bias``, as IPA (silence as ``SIL``).

    Each phone starts and ends ``delay_s`` later than its frames.
    """
    from .calibration import calibration

    graph = class_loop(tuple(sorted(bias.items())))
    confidence = calibration().recognition_confidence
    segments: list[PhonemeSegment] = []
    for first, scores in pieces:
        path, _ = viterbi_module.search(graph, scores)
        offset = first / FPS + delay_s
        for phone in viterbi_module.phones_of_path(graph, path, scores):
            start, end = max(offset + phone.start / FPS, 0.0), max(offset + phone.end / FPS, 0.0)
            if phone.phoneme == SILENCE:
                segments.append(PhonemeSegment(SILENCE, start, end))
            else:
                segments.append(PhonemeSegment(english_as_ipa(phone.phoneme), start, end,
                                               stress=phonemes.default_stress(phone.phoneme), confidence=confidence))
    return segments


def english_class(phone: str) -> str:
    """The Madsen-4 class of a pocketsphinx phone (``sil`` for silence and fillers), for :data:`RECOGNITION_BIAS`.

    >>> [english_class(p) for p in ("M", "UW", "F", "T", "SIL", "+NSN+")]
    ['closed', 'oval', 'FV', 'other', 'sil', 'sil']
    """
    from ..visemes import viseme_set

    name = phonemes.from_pocketsphinx(phone)
    return "sil" if name == SILENCE else str(viseme_set("madsen4").viseme_of(english_as_ipa(name)))


@functools.lru_cache(maxsize=16)
def class_loop(bias: tuple[tuple[str, float], ...] = tuple(sorted(RECOGNITION_BIAS.items())),
               penalty: float = RECOGNITION_PENALTY) -> viterbi_module.Graph:
    """Free recognition: any sequence of the model's context-independent phones (SIL included, no other filler).

    Each phone's own three-state HMM (not a triphone's); entering a phone
    costs ``penalty`` plus the ``bias`` (name, value pairs) of its
    :func:`english_class` and of the phone itself (``M``: a pocketsphinx
    phone's name).
    """
    from .acoustic_model import load_model

    model = load_model()
    builder = viterbi_module._Builder(model)
    biases = dict(bias)
    firsts: list[tuple[int, float]] = []
    exits: list[tuple[int, float]] = []
    for phone in model.ci_phones:
        if phone.startswith("+"):
            continue
        index = model.phone_index(phone)
        senones = [int(v) for v in model.phone_senones[index]]
        first = len(builder.senones)
        builder.units.append(viterbi_module._Unit(phone, "", -1, first))
        builder.senones.extend(senones)
        builder.state_unit.extend([len(builder.units) - 1] * len(senones))
        arcs, leaving = builder._topology(int(model.phone_tmat[index]), len(senones))
        builder.arcs.extend((first + i, first + j, lp) for i, j, lp in arcs)
        exits.extend((first + i, lp) for i, lp in leaving)
        firsts.append((first, penalty + biases.get(english_class(phone), 0.0) + biases.get(phone, 0.0)))
    for first, cost in firsts:
        builder.enter(exits, first, cost)
    return viterbi_module.Graph.build(builder, [(f, 0.0) for f, _ in firsts], [(s, lp, 0) for s, lp in exits])


def english_as_ipa(phoneme: str) -> str:
    """The IPA phone of an ARPAbet phoneme (the inventory's English table).

    >>> english_as_ipa("M"), english_as_ipa("UW"), english_as_ipa("F")
    ('m', 'u', 'f')
    """
    return str(ipa._table()["english"][phoneme])


def align_in(audio: Audio, transcript: str, language: str, method: str = "english_model", refine: bool = True,
             releases: bool = True, murmur_window_s: float = MURMUR_WINDOW_S,
             release_shifts: Mapping[tuple[str, str], float] = BILABIAL_RELEASE_S) -> PhonemeTrack:
    """Align ``audio`` with its ``transcript`` in ``language`` (see the module docstring).

    ``method`` is ``"english_model"`` (forced alignment on the English
    acoustic model; the warp where that fails, with a warning) or
    ``"warp"``. ``refine`` runs :func:`usdface.speech.refine.refine_segments`
    after either, then ``releases`` :func:`stop_releases`,
    :func:`murmur_releases` (within ``murmur_window_s``) and
    :func:`bilabial_releases` (by ``release_shifts``).
    """
    rendering = render(transcript, language)
    silent = silent_frames(audio)
    if not has_speech(audio, silent):
        track = silent_track(audio, "alignment", rendering.spoken)
        return replace(track, language=language)
    warnings: tuple[str, ...] = ()
    engine = f"{rendering.engine}, warped"
    if method == "english_model":
        segments, error = english_model_segments(audio, rendering)
        engine = f"{engine_name('alignment')} with {rendering.engine}'s phones as English phones"
        if error:
            log.info("the English acoustic model failed (%s); warping espeak-ng's rendering instead", error)
            warnings = (f"{error}; the rendering of the transcript was warped onto the audio instead",)
            segments, engine = warped_segments(audio.samples, rendering), f"{rendering.engine}, warped"
    elif method == "warp":
        segments = warped_segments(audio.samples, rendering)
    else:
        raise ValueError(f"unknown alignment method {method!r}")
    if refine:
        from .refine import refine_segments

        segments = refine_segments(audio.samples, audio.sample_rate, finish(segments, audio))
    if releases:
        segments = stop_releases(finish(segments, audio), audio.samples, audio.sample_rate)
        segments = murmur_releases(segments, audio.samples, audio.sample_rate, murmur_window_s)
        segments = bilabial_releases(segments, release_shifts)
    return PhonemeTrack(finish(segments, audio), audio.duration, "alignment", engine, rendering.spoken, audio.path,
                        warnings, language=language)


def english_model_segments(audio: Audio, rendering: Rendering) -> tuple[list[PhonemeSegment], str]:
    """The rendering's phones placed by forced alignment on the English acoustic model, and an error ("" when none).

    Each word's pronunciation is its IPA phones' :func:`usdface.ipa.english_phones`
    one after another; pieces as :func:`usdface.speech.align.align_audio`
    cuts them, starts corrected by the English calibration, then each IPA
    phone spans the English phones that stand for it.
    """
    from .align import align_pronunciations
    from .calibration import corrected_times

    words: list[list[PhonemeSegment]] = []
    for segment in rendering.segments:
        if segment.is_silence:
            continue
        if not words or words[-1][0].word_index != segment.word_index:
            words.append([])
        words[-1].append(segment)
    lexicon = [[tuple(e for s in word for e in ipa.english_phones(s.phoneme))] for word in words]
    pieces, error = align_pronunciations(audio, [word[0].word or "_" for word in words], lexicon)
    result: list[PhonemeSegment] = []
    aligned_words = 0
    for piece in pieces:
        spans: dict[int, list[tuple[float, float]]] = {}
        for phone, span in zip(piece.phones, corrected_times(piece.phones, "alignment", piece.offset)):
            if phone.word_slot < 0:
                result.append(PhonemeSegment(SILENCE, *span))
            else:
                spans.setdefault(piece.first_word + phone.word_slot, []).append(span)
        for number, times in sorted(spans.items()):
            aligned_words += 1
            cursor = 0
            for segment in words[number]:
                count = len(ipa.english_phones(segment.phoneme))
                mine = times[cursor: cursor + count]
                cursor += count
                if mine:
                    result.append(replace(segment, start=mine[0][0], end=mine[-1][1]))
    if not error and aligned_words < len(words):
        error = f"the English acoustic model aligned {aligned_words} of the transcript's {len(words)} words"
    return sorted(result, key=lambda s: s.start), error


def render(transcript: str, language: str, rate: float | None = None, pitch: float | None = None) -> Rendering:
    """espeak-ng's rendering of ``transcript`` in ``language`` (a voice: ``fr``, ``cs+m3`` ...), closures included."""
    spoken = text_module.normalise(transcript, language=espeak.voice_language(language))
    if not spoken.strip():
        raise TextError(f"the transcript {transcript!r} has no words to align")
    raw = espeak.raw_synthesis(spoken, language, ipa=True, rate=rate, pitch=pitch)
    if raw.pcm.size == 0:
        raise TextError(f"espeak-ng said nothing for the transcript {transcript!r}")
    segments = espeak.ipa_track_segments(raw, spoken, espeak.ipa_words(spoken, language), language)
    samples = from_samples(raw.pcm.astype(np.float32) / 32768.0, raw.sample_rate).samples
    return Rendering(samples, tuple(closure_starts(segments, samples, SAMPLE_RATE)), f"espeak-ng {raw.version} voice {language}", spoken)


def voiceless_stop(phone: str) -> bool:
    """Whether ``phone`` is a voiceless stop or affricate (its closure is silent).

    >>> voiceless_stop("p"), voiceless_stop("ts"), voiceless_stop("b"), voiceless_stop("m")
    (True, True, False, False)
    """
    if phone == SILENCE:
        return False
    first = ipa.features(phone).segments[0]
    return first.kind == ipa.CONSONANT and first.manner == "stop" and not first.voiced


def closure_starts(segments: Sequence[PhonemeSegment], samples: np.ndarray, sample_rate: int) -> list[PhonemeSegment]:
    """``segments`` with each voiceless stop after a phone starting at its closure (the silence before its release).

    espeak-ng's phoneme event for a voiceless stop is at its release; its
    closure is the near-silence (:data:`CLOSURE_BELOW_DB`) at the end of the
    phone before, at most :data:`MAX_CLOSURE_S`, and never more than that
    phone less 10 ms. After a pause the stop keeps its start.
    """
    hop = max(int(round(CLOSURE_HOP_S * sample_rate)), 1)
    count = samples.size // hop
    if count == 0:
        return list(segments)
    power = np.mean(samples[: count * hop].astype(np.float64).reshape(count, hop) ** 2, axis=1)
    levels = 10.0 * np.log10(power + 1e-12)
    quiet = levels < float(np.percentile(levels, 99)) - CLOSURE_BELOW_DB
    result = list(segments)
    for index in range(1, len(result)):
        segment, before = result[index], result[index - 1]
        if before.is_silence or abs(before.end - segment.start) > 1e-9 or not voiceless_stop(segment.phoneme):
            continue
        stop = int(segment.start * sample_rate) // hop
        limit = max(int(math.ceil((before.start + 0.01) * sample_rate / hop)), stop - int(MAX_CLOSURE_S * sample_rate / hop))
        first = stop
        while first - 1 >= limit and first - 1 < count and quiet[first - 1]:
            first -= 1
        if first < stop:
            start = first * hop / sample_rate
            result[index] = replace(segment, start=start)
            result[index - 1] = replace(before, end=start)
    return result


def _stop(phone: str) -> bool:
    """Whether ``phone`` starts with a stop closure (a stop or an affricate, voiced or not)."""
    if phone == SILENCE:
        return False
    first = ipa.features(phone).segments[0]
    return first.kind == ipa.CONSONANT and first.manner == "stop"


def stop_releases(segments: Sequence[PhonemeSegment], samples: np.ndarray, sample_rate: int) -> list[PhonemeSegment]:
    """``segments`` with each stop after a pause, at the start, or longer than :data:`MAX_CLOSURE_S` starting at its release.

    After a pause (and at the start of the audio) a stop's closure is part of
    the silence, and the stop starts at its release, as espeak-ng's phoneme
    events and :func:`closure_starts` have it. A forced aligner cannot see
    where silence turns into closure, and it may run a pause into the stop
    after it: a stop that long is a pause and then a stop. The release is
    the strongest rise of the level (5 ms windows, :data:`CLOSURE_HOP_S`
    apart, the mean of two after less the mean of two before) inside the
    stop, leaving it at least 10 ms; the time before it joins the pause
    before, or becomes one.
    """
    hop = max(int(round(CLOSURE_HOP_S * sample_rate)), 1)
    levels = frame_levels_db(samples, sample_rate, CLOSURE_HOP_S, 2 * CLOSURE_HOP_S)
    result = list(segments)
    index = 0
    while index < len(result):
        segment = result[index]
        before = result[index - 1] if index else None
        touching = before is not None and abs(before.end - segment.start) <= 1e-9
        after_pause = before is None or (touching and before.is_silence)
        too_long = touching and not after_pause and segment.end - segment.start > MAX_CLOSURE_S
        if not _stop(segment.phoneme) or not (after_pause or too_long):
            index += 1
            continue
        floor = before.start + 0.01 if before is not None else 0.0
        first = max(int(math.ceil(max(segment.start, floor) * sample_rate / hop)), 2)
        last = min(int((segment.end - 0.01) * sample_rate / hop), levels.size - 3)
        if last <= first:
            index += 1
            continue
        hops = np.arange(first, last)
        rise = (levels[hops + 1] + levels[hops + 2] - levels[hops - 1] - levels[hops]) / 2.0
        start = float(hops[int(np.argmax(rise))]) * hop / sample_rate
        if before is None:
            if start > 0.01:
                result[index] = replace(segment, start=start)
                result.insert(0, PhonemeSegment(SILENCE, 0.0, start))
                index += 1
        elif before.is_silence:
            result[index] = replace(segment, start=start)
            result[index - 1] = replace(before, end=start)
        else:
            result[index] = replace(segment, start=start)
            result.insert(index, PhonemeSegment(SILENCE, segment.start, start))
            index += 1
        index += 1
    return result


def bilabial(phone: str) -> bool:
    """Whether ``phone`` starts with the lips closed or nearly (a bilabial stop, nasal or fricative).

    >>> bilabial("m"), bilabial("β"), bilabial("pf"), bilabial("w"), bilabial("f")
    (True, True, True, False, False)
    """
    if phone == SILENCE:
        return False
    first = ipa.features(phone).segments[0]
    return first.kind == ipa.CONSONANT and first.place == "bilabial" and first.manner != "approximant"


def rounded(phone: str) -> bool:
    """Whether ``phone`` starts with the lips rounded: a close or close-mid rounded vowel, or a rounded approximant.

    >>> rounded("u"), rounded("ø"), rounded("w"), rounded("ɔ"), rounded("a")
    (True, True, True, False, False)
    """
    if phone == SILENCE:
        return False
    first = ipa.features(phone).segments[0]
    if not first.rounded:
        return False
    return first.height >= 0.5 if first.kind == ipa.VOWEL else first.manner == "approximant"


def bilabial_nasal(phone: str) -> bool:
    """Whether ``phone`` starts with a bilabial nasal.

    >>> bilabial_nasal("m"), bilabial_nasal("mʲ"), bilabial_nasal("b"), bilabial_nasal("n")
    (True, True, False, False)
    """
    if phone == SILENCE:
        return False
    first = ipa.features(phone).segments[0]
    return first.kind == ipa.CONSONANT and first.place == "bilabial" and first.manner == "nasal"


def opens(phone: str) -> bool:
    """Whether ``phone`` starts with the mouth open: a vowel or a central approximant.

    >>> opens("a"), opens("j"), opens("w"), opens("l"), opens("d"), opens(SILENCE)
    (True, True, True, False, False, False)
    """
    if phone == SILENCE:
        return False
    first = ipa.features(phone).segments[0]
    return first.kind == ipa.VOWEL or first.manner == "approximant"


def murmur_releases(segments: Sequence[PhonemeSegment], samples: np.ndarray, sample_rate: int,
                    window_s: float = MURMUR_WINDOW_S) -> list[PhonemeSegment]:
    """``segments`` with each bilabial nasal that runs into a phone ending where its murmur opens, up to ``window_s`` later.

    The lips open where the level rises from the nasal murmur into the next
    phone: the end moves to the strongest rise (the mean level, Hann windows
    of 10 ms every :data:`MURMUR_HOP_S`, of :data:`MURMUR_SPAN` hops after
    less that of as many before) from the current end to ``window_s`` later,
    never earlier and leaving both phones 10 ms, where the next phone
    :func:`opens`. See :data:`MURMUR_WINDOW_S`.
    """
    result = list(segments)
    if window_s <= 0:
        return result
    hop = max(int(round(MURMUR_HOP_S * sample_rate)), 1)
    length = 4 * hop
    weights = np.hanning(length) ** 2
    for index in range(len(result) - 1):
        segment, after = result[index], result[index + 1]
        if abs(segment.end - after.start) > 1e-9 or not bilabial_nasal(segment.phoneme) or not opens(after.phoneme):
            continue
        first = max(int(round(segment.end * sample_rate / hop)), int(math.ceil((segment.start + 0.01) * sample_rate / hop)))
        last = int(round(min(segment.end + window_s, after.end - 0.01) * sample_rate / hop))
        if last < first:
            continue
        centres = np.arange(first - MURMUR_SPAN, last + MURMUR_SPAN) * hop
        offsets = centres[:, None] - length // 2 + np.arange(length)[None, :]
        inside = (offsets >= 0) & (offsets < samples.size)
        window = np.where(inside, np.asarray(samples, dtype=np.float64)[np.clip(offsets, 0, max(samples.size - 1, 0))], 0.0)
        levels = 10.0 * np.log10((window ** 2 * weights).sum(axis=1) + 1e-12)
        sums = np.concatenate(([0.0], np.cumsum(levels)))
        at = np.arange(MURMUR_SPAN, MURMUR_SPAN + last - first + 1)
        rise = (sums[at + MURMUR_SPAN] - 2.0 * sums[at] + sums[at - MURMUR_SPAN]) / MURMUR_SPAN
        end = float(first + int(np.argmax(rise))) * hop / sample_rate
        if segment.start < end < after.end and abs(end - segment.end) > 1e-9:
            result[index] = replace(segment, end=end)
            result[index + 1] = replace(after, start=end)
    return result


def release_class(phone: str) -> str | None:
    """The class of a bilabial closure for :data:`BILABIAL_RELEASE_S`: ``nasal``, ``voiced`` or ``voiceless`` (a stop), else None.

    >>> release_class("m"), release_class("bʰ"), release_class("pf"), release_class("β"), release_class("t")
    ('nasal', 'voiced', 'voiceless', None, None)
    """
    if not bilabial(phone):
        return None
    first = ipa.features(phone).segments[0]
    if first.manner == "nasal":
        return "nasal"
    if first.manner == "stop":
        return "voiced" if first.voiced else "voiceless"
    return None


def release_context(phone: str) -> str:
    """What a bilabial closure runs into, for :data:`BILABIAL_RELEASE_S`: ``pause``, ``rounded``, ``open`` or ``consonant``.

    >>> [release_context(p) for p in (SILENCE, "u", "w", "a", "j", "l", "t")]
    ['pause', 'rounded', 'rounded', 'open', 'open', 'consonant', 'consonant']
    """
    if phone == SILENCE:
        return "pause"
    if rounded(phone):
        return "rounded"
    return "open" if opens(phone) else "consonant"


def bilabial_releases(segments: Sequence[PhonemeSegment],
                      shifts: Mapping[tuple[str, str], float] = BILABIAL_RELEASE_S) -> list[PhonemeSegment]:
    """``segments`` with each bilabial closure ending ``shifts[class, context]`` later (earlier where negative).

    The key is the closure's :func:`release_class` and the
    :func:`release_context` of the phone it runs into; a closure must touch
    that phone, and each phone keeps at least 5 ms. See
    :data:`BILABIAL_RELEASE_S`.
    """
    result = list(segments)
    if not shifts:
        return result
    for index in range(len(result) - 1):
        segment, after = result[index], result[index + 1]
        if abs(segment.end - after.start) > 1e-9:
            continue
        kind = release_class(segment.phoneme)
        seconds = shifts.get((kind, release_context(after.phoneme)), 0.0) if kind else 0.0
        if not seconds:
            continue
        end = min(max(segment.end + seconds, segment.start + 0.005), after.end - 0.005)
        if segment.start < end < after.end:
            result[index] = replace(segment, end=end)
            result[index + 1] = replace(after, start=end)
    return result


def features(samples: np.ndarray) -> np.ndarray:
    """Cepstra (pocketsphinx's front end, 100 frames a second) with their mean removed, and their differences."""
    pcm = np.clip(np.asarray(samples, dtype=np.float64) * 32767.0, -32768, 32767).astype(np.int16)
    values = cepstra(pcm, FPS).astype(np.float64)
    values -= values.mean(axis=0)
    padded = np.pad(values, ((2, 2), (0, 0)), mode="edge")
    deltas = (padded[3:-1] - padded[1:-3] + 2.0 * (padded[4:] - padded[:-4])) / 10.0
    return np.hstack([values, deltas])


@dataclass(frozen=True)
class _Rows:
    """The rendering as warp rows: features, whether a row may be skipped, and which segment each row is (-1: a pause)."""

    features: np.ndarray
    optional: np.ndarray
    owner: np.ndarray


def _rows(rendering: Rendering, rendered: np.ndarray, template: np.ndarray) -> _Rows:
    levels = frame_levels_db(rendering.samples, SAMPLE_RATE, 1.0 / FPS, 0.025)
    levels = np.concatenate([levels, np.full(max(len(rendered) - levels.size, 0), levels[-1] if levels.size else 0.0)])
    quiet = levels[: len(rendered)] < float(np.percentile(levels, 99)) - CLOSURE_BELOW_DB
    rows: list[np.ndarray] = []
    optional: list[bool] = []
    owner: list[int] = []
    segments = rendering.segments
    for index, segment in enumerate(segments):
        if segment.is_silence:
            rows.append(template)
            optional.append(True)
            owner.append(-1)
            continue
        if index and not segments[index - 1].is_silence and segments[index - 1].word_index != segment.word_index:
            rows.append(template)
            optional.append(True)
            owner.append(-1)
        first = min(int(round(segment.start * FPS)), len(rendered) - 1)
        last = max(int(round(segment.end * FPS)), first + 1)
        for frame in range(first, last):
            frame = min(frame, len(rendered) - 1)
            rows.append(template if quiet[frame] else rendered[frame])
            optional.append(False)
            owner.append(index)
    return _Rows(np.array(rows), np.array(optional, dtype=bool), np.array(owner, dtype=np.int64))


def warped_segments(samples: np.ndarray, rendering: Rendering) -> list[PhonemeSegment]:
    """The rendering's segments placed on the recording ``samples`` (16 kHz) by the warp (see the module docstring)."""
    recorded = features(samples)
    rendered = features(rendering.samples)
    quiet = np.argsort(recorded[:, 0])[: max(int(len(recorded) * QUIET_SHARE), 1)]
    rows = _rows(rendering, rendered, recorded[quiet].mean(axis=0))
    path = warp(rows.features, recorded, rows.optional)
    duration = samples.size / SAMPLE_RATE
    pieces: list[tuple[int, int]] = []  # (row owner, first recording frame)
    for row, frame in path:
        owner = int(rows.owner[row]) if not rows.optional[row] else -1 - int(row)
        if not pieces or pieces[-1][0] != owner:
            pieces.append((owner, int(frame)))
    segments: list[PhonemeSegment] = []
    for number, (owner, frame) in enumerate(pieces):
        start = frame / FPS
        end = pieces[number + 1][1] / FPS if number + 1 < len(pieces) else duration
        if end <= start:
            continue
        if owner < 0:
            if segments and segments[-1].is_silence:
                segments[-1] = replace(segments[-1], end=end)
            else:
                segments.append(PhonemeSegment(SILENCE, start, end))
            continue
        segments.append(replace(rendering.segments[owner], start=start, end=end))
    return segments


def _distances(rows: np.ndarray, columns: np.ndarray) -> np.ndarray:
    squared = (rows ** 2).sum(axis=1)[:, None] + (columns ** 2).sum(axis=1)[None, :] - 2.0 * rows @ columns.T
    return np.sqrt(np.maximum(squared, 0.0))


def warp(rows: np.ndarray, columns: np.ndarray, optional: np.ndarray | None = None) -> list[tuple[int, int]]:
    """The warp path ``[(row, column), ...]`` of ``rows`` onto ``columns`` (feature vectors), Euclidean cost.

    Steps go right, down or diagonally (the diagonal costs twice); the path
    runs from the first column to the last, and from the first row to the
    last, except that an ``optional`` row may be skipped (also the first and
    the last). Coarse first, then in a band (see the module docstring).

    >>> a = np.array([[0.0], [1.0], [2.0]]); b = np.array([[0.0], [0.0], [1.0], [2.0]])
    >>> warp(a, b)
    [(0, 0), (0, 1), (1, 2), (2, 3)]
    """
    n, m = len(rows), len(columns)
    optional = np.zeros(n, dtype=bool) if optional is None else np.asarray(optional, dtype=bool)
    factor = max(COARSE, int(math.ceil(math.sqrt(n * m / COARSE_CELLS))))
    if n * m <= 4 * COARSE_CELLS or min(n, m) < 4 * factor:
        low, high = np.zeros(n, dtype=np.int64), np.full(n, m, dtype=np.int64)
    else:
        coarse = _band_warp(_averaged(rows, factor), _averaged(columns, factor), np.zeros(-(-n // factor), dtype=bool),
                            np.zeros(-(-n // factor), dtype=np.int64), np.full(-(-n // factor), -(-m // factor), dtype=np.int64))
        low, high = _band(coarse, factor, n, m, max(BAND_FRAMES, 2 * factor))
    return _band_warp(rows, columns, optional, low, high)


def _averaged(values: np.ndarray, factor: int) -> np.ndarray:
    count = -(-len(values) // factor)
    padded = np.concatenate([values, np.repeat(values[-1:], count * factor - len(values), axis=0)])
    return padded.reshape(count, factor, -1).mean(axis=1)


def _band(coarse: list[tuple[int, int]], factor: int, n: int, m: int, radius: int) -> tuple[np.ndarray, np.ndarray]:
    """For each fine row, the columns within ``radius`` of the coarse path (monotone, covering both ends)."""
    low = np.full(n, m, dtype=np.int64)
    high = np.zeros(n, dtype=np.int64)
    for row, column in coarse:
        first, last = row * factor, min((row + 1) * factor, n)
        low[first:last] = np.minimum(low[first:last], column * factor)
        high[first:last] = np.maximum(high[first:last], min((column + 1) * factor, m))
    low = np.maximum(np.minimum.accumulate(low[::-1])[::-1] - radius, 0)
    high = np.minimum(np.maximum.accumulate(high) + radius, m)
    low[0], high[-1] = 0, m
    return low, high


def _band_warp(rows: np.ndarray, columns: np.ndarray, optional: np.ndarray, low: np.ndarray, high: np.ndarray) -> list[tuple[int, int]]:
    """DTW within columns ``low[i]`` to ``high[i]`` of each row ``i`` (see :func:`warp`).

    Each row is one vectorised scan: with ``A[j]`` the best of the row above
    at ``j`` and diagonally before, ``D[j] = c[j] + min(A[j], D[j - 1])`` is
    the cumulative cost plus a running minimum.
    """
    n = len(rows)
    width = int((high - low).max())
    table = np.full((n, width), np.inf)
    starts = np.zeros(n, dtype=bool)
    starts[0] = True
    if n > 1 and optional[0]:
        starts[1] = True

    def previous(row: int, first: int, last: int) -> np.ndarray:
        """The table's row ``row`` at columns ``first`` to ``last`` (inf outside its band)."""
        values = np.full(last - first, np.inf)
        lo, hi = max(first, int(low[row])), min(last, int(high[row]))
        if hi > lo:
            values[lo - first: hi - first] = table[row, lo - low[row]: hi - low[row]]
        return values

    for i in range(n):
        first, last = int(low[i]), int(high[i])
        cost = _distances(rows[i:i + 1], columns[first:last])[0]
        above = [i - 1] if i else []
        if i >= 2 and optional[i - 1]:
            above.append(i - 2)
        total = np.cumsum(cost)
        if above:
            vertical = np.minimum.reduce([previous(r, first, last) for r in above])
            diagonal = np.minimum.reduce([previous(r, first - 1, last - 1) for r in above]) if first else None
            best = vertical.copy()
            if diagonal is not None:
                best = np.minimum(best, diagonal + cost)
            else:
                best[1:] = np.minimum(best[1:], vertical[:-1] + cost[1:])
            if starts[i] and first == 0:
                best[0] = min(best[0], 0.0)
            shifted = np.concatenate(([0.0], total[:-1]))
            table[i, : last - first] = total + np.minimum.accumulate(best - shifted)
        elif first == 0:
            table[i, : last - first] = total
    return _walk_back(rows, columns, optional, low, high, table, starts)


def _walk_back(rows: np.ndarray, columns: np.ndarray, optional: np.ndarray, low: np.ndarray, high: np.ndarray,
               table: np.ndarray, starts: np.ndarray) -> list[tuple[int, int]]:
    n, m = len(rows), len(columns)

    def value(row: int, column: int) -> float:
        if column < low[row] or column >= high[row]:
            return math.inf
        return float(table[row, column - low[row]])

    ends = [n - 1] + ([n - 2] if n >= 2 and optional[n - 1] else [])
    i, j = min(ends, key=lambda row: value(row, m - 1)), m - 1
    path = [(i, j)]
    while not (j == 0 and starts[i]):
        cost = float(_distances(rows[i:i + 1], columns[j:j + 1])[0, 0])
        above = ([i - 1] if i else []) + ([i - 2] if i >= 2 and optional[i - 1] else [])
        options = [(value(i, j - 1), i, j - 1)] if j else []
        for row in above:
            options.append((value(row, j), row, j))
            if j:
                options.append((value(row, j - 1) + cost, row, j - 1))
        best = min(options)
        if not math.isfinite(best[0]):
            break
        _, i, j = best
        path.append((i, j))
    return path[::-1]
