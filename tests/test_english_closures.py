"""English lip closures: a bilabial stop starts at its closure's silence, closure ends move by the English fit, and the
lips' truth of the fit and the benchmark starts espeak-ng's stops where their silence starts."""

from __future__ import annotations

import numpy as np
import pytest

from usdface.speech import calibration_fit, lip_closures, refine
from usdface.speech.calibration_fit import Take
from usdface.speech.lip_closures import ENGLISH_RELEASE_S, english_closures
from usdface.speech.sphinx import Phone
from usdface.track import SILENCE, PhonemeSegment, PhonemeTrack

RATE = 16000


def _sound_silence_sound(silence_from: float, silence_to: float, length: float) -> np.ndarray:
    """A tone with digital silence from ``silence_from`` to ``silence_to`` seconds."""
    samples = np.sin(np.arange(int(length * RATE)) / 3.0).astype(np.float32)
    samples[int(silence_from * RATE):int(silence_to * RATE)] = 0.0
    return samples


def test_a_bilabial_stop_after_a_phone_starts_where_its_closure_silence_starts():
    levels = lip_closures.hop_levels(_sound_silence_sound(0.1, 0.2, 0.4), RATE)
    late = [PhonemeSegment("AA", 0.0, 0.15), PhonemeSegment("P", 0.15, 0.22), PhonemeSegment("AA", 0.22, 0.4)]
    moved = english_closures(late, levels, RATE, 25.0, {})
    assert moved[1].start == pytest.approx(0.1, abs=0.003) and moved[0].end == moved[1].start
    assert moved[1].end == late[1].end and [s.phoneme for s in moved] == ["AA", "P", "AA"]
    not_bilabial = [late[0], PhonemeSegment("T", 0.15, 0.22), late[2]]
    assert english_closures(not_bilabial, levels, RATE, 25.0, {}) == not_bilabial
    after_pause = [PhonemeSegment(SILENCE, 0.0, 0.15), late[1], late[2]]
    assert english_closures(after_pause, levels, RATE, 25.0, {}) == after_pause
    assert english_closures(late, levels, RATE, None, {}) == late


def test_an_english_closure_end_moves_by_its_class_and_what_it_runs_into():
    levels = lip_closures.hop_levels(np.ones(RATE, dtype=np.float32), RATE)  # no silence: only the ends move
    segments = [PhonemeSegment("AA", 0.0, 0.1), PhonemeSegment("B", 0.1, 0.2), PhonemeSegment("UW", 0.2, 0.3),
                PhonemeSegment("M", 0.3, 0.4), PhonemeSegment("AA", 0.4, 0.5), PhonemeSegment("P", 0.5, 0.6),
                PhonemeSegment("T", 0.6, 0.7), PhonemeSegment("S", 0.7, 0.8)]
    moved = english_closures(segments, levels, RATE)
    shifts = ENGLISH_RELEASE_S
    assert moved[1].end == moved[2].start == pytest.approx(0.2 + shifts.get(("voiced", "rounded"), 0.0))
    assert moved[3].end == moved[4].start == pytest.approx(0.4 + shifts.get(("nasal", "open"), 0.0))
    assert moved[5].end == moved[6].start == pytest.approx(0.6 + shifts.get(("voiceless", "consonant"), 0.0))
    assert moved[7] == segments[7] and [s.phoneme for s in moved] == [s.phoneme for s in segments]


def test_english_ipa_covers_the_inventory():
    from usdface.phonemes import inventory

    for phoneme in inventory():
        if phoneme != SILENCE:
            assert lip_closures.release_context(lip_closures.english_ipa(phoneme)) in {"rounded", "open", "consonant"}


def _take(engine: str, samples: np.ndarray, spans: list[tuple[str, float, float]], aligned: list[tuple[str, float, float]]) -> Take:
    truth = PhonemeTrack(tuple(PhonemeSegment(*span) for span in spans), spans[-1][2], "tts")
    phones = tuple(Phone(name, int(round(start * 100)), int(round(end * 100)), 0.0) for name, start, end in aligned)
    levels = lip_closures.hop_levels(samples, RATE)
    return Take(engine, "test", truth, phones, refine.features(samples, RATE), levels=levels,
                lips=calibration_fit.lip_truth(truth, engine, levels, RATE))


def test_the_lips_truth_starts_espeak_ng_stops_at_their_silence_and_keeps_flite():
    samples = _sound_silence_sound(0.1, 0.2, 0.4)
    spans = [("AA", 0.0, 0.2), ("P", 0.2, 0.25), ("AA", 0.25, 0.4)]  # espeak-ng: the stop's event at its release
    espeak = _take("espeak-ng", samples, spans, spans)
    assert espeak.lip_track.segments[1].start == pytest.approx(0.1, abs=0.003)
    assert espeak.lip_track.segments[0].end == espeak.lip_track.segments[1].start
    assert espeak.truth.segments[1].start == 0.2
    flite = _take("flite", samples, spans, spans)
    assert flite.lip_track == flite.truth


def test_closed_scores_count_frames_of_the_lips_truth():
    truth = PhonemeTrack((PhonemeSegment("AA", 0.0, 0.1), PhonemeSegment("P", 0.1, 0.2), PhonemeSegment("AA", 0.2, 0.3)), 0.3, "tts")
    ours = [PhonemeSegment("AA", 0.0, 0.15), PhonemeSegment("P", 0.15, 0.25), PhonemeSegment("AA", 0.25, 0.3)]
    recall, precision = calibration_fit.closed_scores([(truth, ours)])
    assert recall == pytest.approx(50.0) and precision == pytest.approx(50.0)
    assert calibration_fit.closed_f1([(truth, list(truth.segments))]) == pytest.approx(100.0)


def test_the_english_closure_fit_finds_the_silence_and_the_median_end_error():
    takes, refined = [], {}
    for voice, late in (("a", 0.03), ("b", 0.04)):
        samples = _sound_silence_sound(0.1, 0.2, 0.5)
        spans = [("AA", 0.0, 0.1), ("P", 0.1, 0.25), ("AA", 0.25, 0.5)]  # flite: the stop from its closure
        take = _take("flite", samples, spans, spans)
        take = Take(take.engine, voice, take.truth, take.phones, take.features, levels=take.levels, lips=take.lips)
        takes.append(take)
        # aligned: the stop starts late, inside its silence, and ends 10 ms early
        refined[id(take)] = [PhonemeSegment("AA", 0.0, 0.1 + late), PhonemeSegment("P", 0.1 + late, 0.24),
                             PhonemeSegment("AA", 0.24, 0.5)]
    takes *= 5  # ten closures of the pair, as a shift needs
    below_db, share, shifts = calibration_fit.fit_english_closures(takes, refined)
    assert below_db is not None and share in calibration_fit.RELEASE_SHARES
    assert shifts == {("voiceless", "open"): pytest.approx(0.01)}


def test_an_aligned_line_starts_its_bilabial_stops_where_the_lips_close(tmp_path):
    from usdface.speech import synthesize
    from usdface.speech.align import align_audio
    from usdface.speech.audio import load_audio

    text = "Wipe the grease off his dirty face. A pot of tea helps to pass the evening. Hop up the steep path."
    truth = synthesize(text, tmp_path / "line.wav", engine="espeak-ng", voice="en-us+m3")
    audio = load_audio(tmp_path / "line.wav")
    lips = calibration_fit.lip_truth(truth, "espeak-ng", lip_closures.hop_levels(audio.samples, audio.sample_rate))
    track = align_audio(audio, text, workers=1)
    ours = [s for i, s in enumerate(track.segments) if s.phoneme == "P" and not track.segments[i - 1].is_silence]
    expected = [s for i, s in enumerate(lips.segments) if s.phoneme == "P" and not lips.segments[i - 1].is_silence]
    assert len(ours) == len(expected) >= 5
    # each closure starts within 15 ms of the silence before espeak-ng's release event, most of them within 3 ms
    errors = np.array([abs(a.start - b.start) for a, b in zip(ours, expected)])
    assert errors.max() < 0.015 and np.median(errors) < 0.003
