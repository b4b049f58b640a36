"""Recorded speech in a language other than English: alignment with a transcript, phone classes without one.

There is no acoustic model of the language, but espeak-ng speaks it: it
turns the transcript into the language's IPA phones, word by word
(:func:`usdface.speech.rendering.render`). With a transcript, each IPA
phone is written as the English phones nearest it by its features
(:func:`usdface.ipa.english_phones`) and pocketsphinx's English acoustic
model force-aligns those pronunciations to the recording
(:func:`english_model_segments`, the pieces and the English start
calibration of :func:`usdface.speech.align.align_audio`); the English-fitted
acoustic refinement (:func:`usdface.speech.refine.refine_segments`) then
moves each boundary to the change in the audio that marks it, and
:mod:`usdface.speech.lip_closures` places the lip closures. This is the
default (``method="english_model"``) because it measures best on every
held-out language of ``benchmarks/bench_languages.py``. Where the English
model fails (a piece it cannot align), the rendering itself is warped onto
the recording (``method="warp"``, :mod:`usdface.speech.warp`), with a warning.

Without a transcript, :mod:`usdface.speech.phone_classes` recognises the
phone classes (``method="phone_loop"``); pocketsphinx's own allphone search
over triphones with its English phone language model
(:func:`usdface.speech.recognize.recognize_audio`) remains as
``method="allphone"``.

The measured approaches and their held-out numbers are in
``benchmarks/bench_languages.py`` and ``benchmarks/README.md``.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import replace
from typing import TYPE_CHECKING

from .. import ipa, phonemes
from ..errors import OptionError
from ..track import SILENCE, PhonemeSegment, PhonemeTrack
from .audio import Audio
from .chunking import has_speech, silent_frames
from .lip_closures import BILABIAL_RELEASE_S, MURMUR_WINDOW_S, bilabial_releases, murmur_releases, stop_releases
from .phone_classes import RECOGNITION_BIAS, RECOGNITION_DELAY_S, phone_loop_pieces, phone_loop_segments
from .recognize import engine_name, finish, recognize_audio, silent_track
from .rendering import Rendering, render
from .warp import warped_segments

if TYPE_CHECKING:
    from .lexicon import Lexicon

log = logging.getLogger(__name__)


def phonemes_for_audio_in(audio: Audio, transcript: str | None, language: str, lexicon: Lexicon | None = None) -> PhonemeTrack:
    """The phones of ``audio`` in ``language`` (not English): aligned with ``transcript`` (and ``lexicon``), else recognised."""
    if transcript is None:
        return recognize_in(audio, language)
    return align_in(audio, transcript, language, lexicon=lexicon)


def recognize_in(audio: Audio, language: str, method: str = "phone_loop",
                 bias: Mapping[str, float] = RECOGNITION_BIAS, delay_s: float = RECOGNITION_DELAY_S) -> PhonemeTrack:
    """Phone recognition without a transcript: English phones, written as IPA (see the module docstring).

    ``method`` is ``"phone_loop"`` (:func:`phone_loop_segments`, with
    ``bias`` and ``delay_s``) or ``"allphone"``
    (pocketsphinx's allphone search, :func:`usdface.speech.recognize.recognize_audio`).
    """
    if method == "allphone":
        track = recognize_audio(audio)
        named = tuple(s if s.is_silence else replace(s, phoneme=ipa.from_arpabet(s.phoneme)) for s in track.segments)
        return replace(track, segments=named, language=language)
    if method != "phone_loop":
        raise ValueError(f"unknown recognition method {method!r}")
    silent = silent_frames(audio)
    if not has_speech(audio, silent):
        return replace(silent_track(audio, "recognition"), language=language)
    segments = phone_loop_segments(phone_loop_pieces(audio, silent), bias, delay_s)
    return PhonemeTrack(finish(segments, audio), audio.duration, "recognition", engine_name("phone loop"), "", audio.path,
                        language=language)


def align_in(audio: Audio, transcript: str, language: str, method: str = "english_model", refine: bool = True,
             releases: bool = True, murmur_window_s: float = MURMUR_WINDOW_S,
             release_shifts: Mapping[tuple[str, str], float] = BILABIAL_RELEASE_S,
             lexicon: Lexicon | None = None) -> PhonemeTrack:
    """Align ``audio`` with its ``transcript`` in ``language`` (see the module docstring).

    ``method`` is ``"english_model"`` (forced alignment on the English
    acoustic model; the warp where that fails, with a warning) or
    ``"warp"``. ``refine`` runs :func:`usdface.speech.refine.refine_segments`
    after either, then ``releases`` :func:`stop_releases`,
    :func:`murmur_releases` (within ``murmur_window_s``) and
    :func:`bilabial_releases` (by ``release_shifts``). A word in ``lexicon``
    (IPA, :mod:`usdface.speech.lexicon`) has the lexicon's phones in place of
    espeak-ng's (:func:`with_lexicon`).
    """
    rendering = with_lexicon(render(transcript, language), lexicon, language)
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


def with_lexicon(rendering: Rendering, lexicon: Lexicon | None, language: str) -> Rendering:
    """``rendering`` with each word of ``lexicon`` said as its first pronunciation, the phones sharing the word's time evenly.

    An English (ARPAbet) lexicon is an :class:`~usdface.errors.OptionError`.
    """
    if lexicon is None or not len(lexicon):
        return rendering
    if lexicon.english:
        raise OptionError(f"the lexicon is English (ARPAbet); a line in {language} takes an IPA lexicon read with its language")
    result: list[PhonemeSegment] = []
    segments = rendering.segments
    index = 0
    while index < len(segments):
        segment = segments[index]
        given = () if segment.is_silence else lexicon.lookup(segment.word)
        if not given:
            result.append(segment)
            index += 1
            continue
        last = index
        while last + 1 < len(segments) and segments[last + 1].word_index == segment.word_index and not segments[last + 1].is_silence:
            last += 1
        start, end, phones = segment.start, segments[last].end, given[0]
        step = (end - start) / len(phones)
        for k, phone in enumerate(phones):
            result.append(replace(segment, phoneme=phone, start=start + k * step, end=end if k == len(phones) - 1 else start + (k + 1) * step,
                                  stress=phonemes.default_stress(phone)))
        index = last + 1
    return replace(rendering, segments=tuple(result))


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

