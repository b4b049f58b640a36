"""Recorded speech in other languages without a transcript: the loop of the English model's context-independent phones."""

from __future__ import annotations

import numpy as np
import pytest

from usdface import ipa
from usdface.speech.align_language import recognize_in
from usdface.speech.audio import from_samples
from usdface.speech.phone_classes import (
    RECOGNITION_BIAS,
    RECOGNITION_PENALTY,
    class_loop,
    english_class,
    phone_loop_pieces,
    phone_loop_segments,
)
from usdface.speech.recognize import NO_SPEECH_WARNING, recognize_audio
from usdface.track import SILENCE
from usdface.visemes import viseme_set

from .test_align_language import LINES, _speech

MADSEN = viseme_set("madsen4")
VOICES = {"fr": "fr+f2", "ru": "ru+m3"}


def _closed_frames(segments, duration: float) -> np.ndarray:
    times = (np.arange(int(duration * 100)) + 0.5) / 100
    closed = np.zeros(times.size, dtype=bool)
    for s in segments:
        if not s.is_silence and MADSEN.viseme_of(s.phoneme) == "closed":
            closed |= (times >= s.start) & (times < s.end)
    return closed


@pytest.mark.parametrize("language", sorted(VOICES))
def test_the_lips_close_on_most_bilabials_and_rarely_elsewhere(language):
    samples, truth = _speech(LINES[language], VOICES[language], rate=160)
    audio = from_samples(samples, 16000)
    track = recognize_in(audio, language)
    assert track.source == "recognition" and track.language == language and "phone loop" in track.engine
    assert all(s.is_silence or not s.phoneme.isupper() for s in track.segments)  # IPA, not ARPAbet
    ours, theirs = _closed_frames(track.segments, audio.duration), _closed_frames(truth, audio.duration)
    assert (ours & theirs).sum() >= 0.35 * theirs.sum()  # closed recall
    assert (ours & theirs).sum() >= 0.8 * ours.sum()  # closed precision
    closures = [s for s in truth if not s.is_silence and MADSEN.viseme_of(s.phoneme) == "closed"]
    touched = [s for s in closures if ours[int(s.start * 100): int(np.ceil(s.end * 100))].any()]
    assert len(touched) >= 3


def test_the_biases_only_change_what_entering_a_phone_costs():
    plain, shipped = class_loop(()), class_loop(tuple(sorted(RECOGNITION_BIAS.items())))
    assert np.array_equal(plain.senones, shipped.senones) and np.array_equal(plain.targets, shipped.targets)
    entered = {unit.first_state: english_class(unit.phone) for unit in plain.units}
    for target, before, after in zip(plain.targets, plain.log_probs, shipped.log_probs):
        name = entered.get(int(target)) if int(target) in entered and before <= RECOGNITION_PENALTY + 1e-9 else None
        phone = next((u.phone for u in plain.units if u.first_state == target), "")
        expected = RECOGNITION_BIAS.get(name, 0.0) + RECOGNITION_BIAS.get(phone, 0.0) if name else 0.0
        assert after - before == pytest.approx(expected)
    assert {english_class(u.phone) for u in plain.units} == {"closed", "oval", "FV", "other", "sil"}


def test_a_piece_later_in_the_audio_gives_the_same_phones_that_much_later():
    samples, _ = _speech(LINES["fr"], VOICES["fr"], rate=160)
    pieces = list(phone_loop_pieces(from_samples(samples, 16000)))
    assert len(pieces) == 1 and pieces[0][0] == 0
    here = phone_loop_segments(pieces)
    later = phone_loop_segments([(1000, pieces[0][1])])
    assert [s.phoneme for s in later] == [s.phoneme for s in here]
    assert all(b.start == pytest.approx(a.start + 10.0) and b.end == pytest.approx(a.end + 10.0) for a, b in zip(here, later))


def test_the_previous_allphone_path_remains_a_method():
    samples, _ = _speech(LINES["ru"], VOICES["ru"], rate=160)
    audio = from_samples(samples, 16000)
    track = recognize_in(audio, "ru", method="allphone")
    english = recognize_audio(audio)
    assert [s.phoneme for s in track.segments] == [s.phoneme if s.is_silence else ipa.from_arpabet(s.phoneme) for s in english.segments]
    with pytest.raises(ValueError):
        recognize_in(audio, "ru", method="nonsense")


def test_silence_gives_a_silent_track_in_the_language():
    track = recognize_in(from_samples(np.zeros(16000, dtype=np.float32), 16000), "fr")
    assert [s.phoneme for s in track.segments] == [SILENCE] and track.language == "fr"
    assert NO_SPEECH_WARNING in track.warnings
