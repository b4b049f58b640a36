"""Recorded speech in other languages: alignment on the English acoustic model (or by warping espeak-ng's rendering), recognition without a transcript."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from usdface.speech import espeak, phonemes_for_audio
from usdface.speech.align import align_audio
from usdface.speech.align_language import align_in
from usdface.speech.audio import from_samples
from usdface.speech.lip_closures import (
    BILABIAL_RELEASE_S,
    bilabial_nasal,
    bilabial_releases,
    murmur_releases,
    opens,
    stop_releases,
)
from usdface.speech.rendering import closure_starts, render
from usdface.speech.warp import warp
from usdface.track import SILENCE, PhonemeSegment
from usdface.visemes import viseme_set

MADSEN = viseme_set("madsen4")
LINES = {
    "fr": "Papa mange une pomme sous le pommier.",
    "ru": "Мама купила папе новую книгу.",
}


def _speech(text: str, voice: str, rate: int) -> tuple[np.ndarray, list[PhonemeSegment]]:
    """Another voice variant and rate than the aligner renders: 16 kHz samples and the rendering's phones (closures included)."""
    from scipy.signal import resample_poly

    raw = espeak.raw_synthesis(text, voice, ipa=True, rate=rate, pitch=70)
    samples = resample_poly(raw.pcm.astype(np.float32) / 32768.0, 160, 220).astype(np.float32)
    spoken = espeak.ipa_track_segments(raw, text, espeak.ipa_words(text, voice), voice)
    return samples, closure_starts(spoken, samples, 16000)


def _closure_onsets(segments) -> list[float]:
    return [s.start for i, s in enumerate(segments)
            if MADSEN.viseme_of(s.phoneme) == "closed" and (i == 0 or MADSEN.viseme_of(segments[i - 1].phoneme) != "closed")]


@pytest.mark.parametrize("language", sorted(LINES))
def test_a_recorded_line_aligns_to_its_words_ipa_phones_and_lip_closures(language):
    text = LINES[language]
    samples, truth = _speech(text, f"{language}+m3", rate=150)
    noisy = samples + np.random.default_rng(0).normal(0, 0.003, samples.size).astype(np.float32)
    track = phonemes_for_audio(from_samples(noisy, 16000), text, language=language)
    assert track.language == language and track.source == "alignment"
    spoken = [s for s in track.segments if not s.is_silence]
    expected = [s for s in render(text, language).segments if not s.is_silence]
    assert [s.phoneme for s in spoken] == [s.phoneme for s in expected]
    assert [s.word for s in spoken] == [s.word for s in expected]
    assert {s.word.lower() for s in spoken} == {w.lower() for w in text.rstrip(".").split()}
    ours, theirs = _closure_onsets(track.segments), _closure_onsets(truth)
    assert len(ours) == len(theirs) >= 3
    assert max(abs(a - b) for a, b in zip(ours, theirs)) < 0.05
    assert np.median([abs(a - b) for a, b in zip(ours, theirs)]) < 0.025


def test_no_transcript_gives_ipa_phone_classes_with_closures():
    samples, truth = _speech(LINES["fr"], "fr+f2", rate=160)
    track = phonemes_for_audio(from_samples(samples, 16000), language="fr")
    assert track.language == "fr" and track.source == "recognition"
    assert all(s.is_silence or not s.phoneme.isupper() for s in track.segments)  # IPA, not ARPAbet
    assert any(MADSEN.viseme_of(s.phoneme) == "closed" for s in track.segments)


def test_english_goes_to_the_english_aligner_unchanged():
    raw = espeak.raw_synthesis("Bob bought a map.", "en-us")
    audio = from_samples(raw.pcm.astype(np.float32) / 32768.0, raw.sample_rate)
    track = phonemes_for_audio(audio, "Bob bought a map.", language="en-gb")
    assert track == align_audio(audio, "Bob bought a map.") and track.language == "en-us"
    assert "B" in [s.phoneme for s in track.segments]


def test_the_warp_may_skip_an_optional_row_and_dwells_on_a_pause():
    rows = np.array([[0.0], [5.0], [1.0], [2.0]])
    columns = np.array([[0.0], [1.0], [2.0]])
    path = warp(rows, columns, np.array([False, True, False, False]))
    assert [r for r, _ in path] == [0, 2, 3]
    paused = warp(np.array([[0.0], [5.0], [1.0]]), np.array([[0.0], [5.0], [5.0], [5.0], [1.0]]), np.array([False, True, False]))
    assert [r for r, _ in paused] == [0, 1, 1, 1, 2]


def test_a_voiceless_stop_starts_at_its_closure():
    rate = 16000
    samples = np.concatenate([np.sin(np.arange(1600) / 3.0), np.zeros(800), np.sin(np.arange(1600) / 3.0)]).astype(np.float32)
    segments = [PhonemeSegment("a", 0.0, 0.15), PhonemeSegment("p", 0.15, 0.2), PhonemeSegment("a", 0.2, 0.25)]
    moved = closure_starts(segments, samples, rate)
    assert moved[1].start == pytest.approx(0.1, abs=0.003) and moved[0].end == moved[1].start
    assert closure_starts([segments[0], PhonemeSegment("b", 0.15, 0.2)], samples, rate)[1].start == 0.15


def test_a_stop_after_a_pause_starts_at_its_release():
    first, _ = _speech("Il dort.", "fr+m3", rate=150)
    second, truth = _speech("Papa mange une pomme.", "fr+m3", rate=150)
    offset = (first.size + 4800) / 16000
    samples = np.concatenate([first, np.zeros(4800, dtype=np.float32), second])
    samples += np.random.default_rng(0).normal(0, 0.003, samples.size).astype(np.float32)
    track = align_in(from_samples(samples, 16000), "Il dort. Papa mange une pomme.", "fr")
    assert "English phones" in track.engine and not track.warnings  # the English acoustic model, no fallback
    segments = list(track.segments)
    index = next(i for i, s in enumerate(segments) if s.phoneme == "p" and s.start > offset - 0.2)
    release = next(s.start for s in truth if s.phoneme == "p") + offset
    assert segments[index - 1].is_silence
    assert abs(segments[index].start - release) < 0.015


def test_a_stop_that_runs_over_a_pause_becomes_a_pause_and_a_stop():
    rate = 16000
    tone = np.sin(np.arange(2400) / 3.0).astype(np.float32)
    samples = np.concatenate([tone, np.zeros(6400, dtype=np.float32), tone])  # sound, 0.4 s of silence from 0.15 s, sound
    long_stop = [PhonemeSegment("a", 0.0, 0.15), PhonemeSegment("p", 0.15, 0.6), PhonemeSegment("a", 0.6, 0.7)]
    moved = stop_releases(long_stop, samples, rate)
    assert [s.phoneme for s in moved] == ["a", SILENCE, "p", "a"]
    assert moved[1].start == 0.15 and moved[2].start == pytest.approx(0.55, abs=0.005) and moved[1].end == moved[2].start
    after_pause = [PhonemeSegment("a", 0.0, 0.15), PhonemeSegment(SILENCE, 0.15, 0.4), PhonemeSegment("b", 0.4, 0.6),
                   PhonemeSegment("a", 0.6, 0.7)]
    moved = stop_releases(after_pause, samples, rate)
    assert [s.phoneme for s in moved] == ["a", SILENCE, "b", "a"] and moved[2].start == pytest.approx(0.55, abs=0.005)
    short = [PhonemeSegment("a", 0.0, 0.5), PhonemeSegment("p", 0.5, 0.6), PhonemeSegment("a", 0.6, 0.7)]
    assert stop_releases(short, samples, rate) == short  # a closure after a phone keeps its start


def test_a_closure_end_moves_by_its_class_and_what_it_runs_into():
    segments = [PhonemeSegment("a", 0.0, 0.1), PhonemeSegment("m", 0.1, 0.2), PhonemeSegment("u", 0.2, 0.3),
                PhonemeSegment("b", 0.3, 0.4), PhonemeSegment("a", 0.4, 0.5), PhonemeSegment("p", 0.5, 0.6),
                PhonemeSegment("w", 0.6, 0.7), PhonemeSegment("b", 0.7, 0.8), PhonemeSegment("d", 0.8, 0.9),
                PhonemeSegment("f", 0.9, 1.0), PhonemeSegment("a", 1.0, 1.1)]
    moved = bilabial_releases(segments)
    assert moved[1].end == moved[2].start == pytest.approx(0.2 + BILABIAL_RELEASE_S["nasal", "rounded"])
    assert moved[3].end == moved[4].start == pytest.approx(0.4 + BILABIAL_RELEASE_S["voiced", "open"])
    assert moved[5].end == moved[6].start == pytest.approx(0.6 + BILABIAL_RELEASE_S["voiceless", "rounded"])
    assert moved[7].end == moved[8].start == pytest.approx(0.8 + BILABIAL_RELEASE_S["voiced", "consonant"])
    assert moved[9:] == segments[9:]  # not a bilabial: unchanged
    assert bilabial_releases(segments, {}) == segments
    assert bilabial_releases(segments, {("voiced", "open"): 0.5})[3:5] == [PhonemeSegment("b", 0.3, 0.495), PhonemeSegment("a", 0.495, 0.5)]


def test_an_m_that_ends_before_its_murmur_opens_moves_to_the_rise_of_the_level():
    text = "Mamie a mis ma main ici."
    samples, truth = _speech(text, "fr+m3", rate=150)
    samples = samples + np.random.default_rng(0).normal(0, 0.003, samples.size).astype(np.float32)
    nasals = [i for i in range(len(truth) - 1) if bilabial_nasal(truth[i].phoneme) and opens(truth[i + 1].phoneme)]
    assert len(nasals) >= 4
    early = list(truth)
    for i in nasals:  # each m ending 25 ms before the vowel's event, inside its murmur
        end = truth[i].end - 0.025
        early[i], early[i + 1] = replace(truth[i], end=end), replace(truth[i + 1], start=end)
    moved = murmur_releases(early, samples, 16000)
    for i in nasals:  # the level rises where the vowel opens, up to about 15 ms before espeak-ng's vowel event
        assert moved[i].end == moved[i + 1].start and moved[i].end - early[i].end >= 0.005
        assert truth[i].end - 0.02 < moved[i].end <= truth[i].end + 0.003
    assert murmur_releases(early, samples, 16000, 0.0) == early
    others = [i for i in range(len(early)) if i not in nasals and i - 1 not in nasals]
    assert [moved[i] for i in others] == [early[i] for i in others]  # only each m and the phone after it move


def test_the_shipped_path_is_its_steps_in_turn():
    samples, _ = _speech(LINES["ru"], "ru+f2", rate=170)
    audio = from_samples(samples + np.random.default_rng(1).normal(0, 0.003, samples.size).astype(np.float32), 16000)
    plain = list(align_in(audio, LINES["ru"], "ru", murmur_window_s=0.0, release_shifts={}).segments)
    assert list(align_in(audio, LINES["ru"], "ru").segments) == bilabial_releases(murmur_releases(plain, audio.samples, 16000))
