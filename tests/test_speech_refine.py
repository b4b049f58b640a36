"""Acoustic boundary refinement on synthetic signals with known change points."""

from __future__ import annotations

import numpy as np
import pytest

from usdface.speech import refine
from usdface.speech.refine import MAX_SHIFT_S, BoundaryModel, boundary_models, refine_segments
from usdface.track import PhonemeSegment

RATE = 16000


def _vowel(seconds: float, rng: np.random.Generator) -> np.ndarray:
    """A voiced, vowel-like stretch: harmonics of 120 Hz with a little noise."""
    t = np.arange(int(seconds * RATE)) / RATE
    wave = sum(np.sin(2 * np.pi * 120 * k * t) / k for k in range(1, 25))
    return 0.3 * wave / np.abs(wave).max() + 0.002 * rng.standard_normal(t.size)


def _hiss(seconds: float, rng: np.random.Generator, level: float = 0.2) -> np.ndarray:
    """Frication-like noise: white noise high-passed by a first difference, twice."""
    noise = rng.standard_normal(int(seconds * RATE) + 2)
    return level * np.diff(noise, 2) / 4


def _quiet(seconds: float, rng: np.random.Generator) -> np.ndarray:
    return 1e-4 * rng.standard_normal(int(seconds * RATE))


def _segments(*spans: tuple[str, float, float]) -> list[PhonemeSegment]:
    return [PhonemeSegment(p, s, e) for p, s, e in spans]


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(7)


def test_a_stop_closure_is_found_from_an_energy_drop(rng):
    # vowel to 0.300 s, closure silence to 0.360 s, then the burst and aspiration
    audio = np.concatenate([_vowel(0.3, rng), _quiet(0.06, rng), _hiss(0.2, rng, 0.4)])
    segments = _segments(("AA", 0.0, 0.318), ("K", 0.318, 0.45), ("AA", 0.45, 0.56))
    models = {"plosive": BoundaryModel("energy_drop", search_s=0.03, context_s=0.01, penalty=0.0)}
    refined = refine_segments(audio, RATE, segments, models)
    assert refined[1].start == pytest.approx(0.300, abs=0.0055)  # a drop reads up to half a window late
    assert refined[0].end == refined[1].start


def test_a_burst_is_found_from_an_energy_rise(rng):
    audio = np.concatenate([_vowel(0.3, rng), _quiet(0.06, rng), _hiss(0.2, rng, 0.4)])
    segments = _segments(("AA", 0.0, 0.3), ("K", 0.3, 0.342), ("HH", 0.342, 0.56))
    models = {"fricative": BoundaryModel("energy_rise", search_s=0.03, context_s=0.01, penalty=0.0)}
    refined = refine_segments(audio, RATE, segments, models)
    assert refined[2].start == pytest.approx(0.360, abs=0.004)
    assert refined[1].start == 0.3  # no model for plosives: left alone


def test_a_fricative_onset_is_found_from_the_high_band(rng):
    # the vowel goes on under the frication, so total energy hardly changes there
    vowel = _vowel(0.8, rng)
    onset = int(0.5 * RATE)
    vowel[onset:] += _hiss(0.8 - 0.5, rng, 0.6)[: vowel.size - onset]
    segments = _segments(("AA", 0.0, 0.478), ("Z", 0.478, 0.8))
    models = {"fricative": BoundaryModel("high_rise", search_s=0.03, context_s=0.01, penalty=0.0)}
    refined = refine_segments(vowel, RATE, segments, models)
    assert refined[1].start == pytest.approx(0.500, abs=0.004)


def test_the_penalty_keeps_a_boundary_near_the_aligner_when_the_audio_is_flat(rng):
    audio = _vowel(1.0, rng)
    segments = _segments(("AA", 0.0, 0.5), ("IY", 0.5, 1.0))
    models = {"unitary": BoundaryModel("spectrum", search_s=0.03, context_s=0.01, penalty=4.0, offset_s=0.002)}
    refined = refine_segments(audio, RATE, segments, models)
    assert refined[1].start == pytest.approx(0.502, abs=0.0026)


def test_boundaries_never_move_more_than_the_limit_nor_out_of_order(rng):
    audio = np.concatenate([_vowel(0.2, rng), _hiss(0.1, rng), _quiet(0.05, rng), _vowel(0.3, rng), _hiss(0.25, rng)])
    edges = np.cumsum(np.concatenate([[0.0], rng.uniform(0.004, 0.09, 18)]))
    edges = edges / edges[-1] * (audio.size / RATE)
    names = ["AA", "S", "K", "M", "IY", "SIL", "F", "L", "UW", "B", "T", "Z", "N", "EH", "P", "SH", "OW", "D"]
    segments = [PhonemeSegment(n, float(a), float(b)) for n, a, b in zip(names, edges, edges[1:])]
    greedy = {name: BoundaryModel(detector, search_s=0.1, context_s=0.005, penalty=0.0, offset_s=0.05)
              for name, detector in zip(("unitary", "fricative", "plosive", "nasal", "silence", "liquid"),
                                        ("spectrum", "high_rise", "energy_drop", "low_drop", "energy_drop", "low_rise"))}
    for models in (greedy, boundary_models()):
        refined = refine_segments(audio, RATE, segments, models)
        assert [s.phoneme for s in refined] == names
        assert refined[0].start == segments[0].start and refined[-1].end == segments[-1].end
        for before, after in zip(segments, refined):
            assert abs(after.start - before.start) <= MAX_SHIFT_S + 1e-9
            assert after.end >= after.start
            assert after.duration >= min(before.duration, refine.MIN_PHONE_S) - 1e-9
        for first, second in zip(refined, refined[1:]):
            assert first.end == second.start
        assert refine_segments(audio, RATE, segments, models) == refined  # deterministic


def test_only_nearby_audio_matters_and_long_audio_is_read_in_runs(rng):
    pattern = np.concatenate([_vowel(0.3, rng), _quiet(0.05, rng), _hiss(0.25, rng), _vowel(0.4, rng)])
    spans = [("AA", 0.0, 0.31), ("K", 0.31, 0.345), ("S", 0.345, 0.62), ("IY", 0.62, 1.0)]
    models = boundary_models()
    alone = refine_segments(pattern, RATE, _segments(*spans), models)
    # the same pattern 30 times over (past BLOCK_S), with loud noise after it
    repeats = 30
    audio = np.concatenate([np.tile(pattern, repeats), 0.9 * rng.standard_normal(RATE * 5)])
    long = _segments(*[(p, s + k * 1.0, e + k * 1.0) for k in range(repeats) for p, s, e in spans])
    refined = refine_segments(audio, RATE, long, models)
    for k in (0, 11, repeats - 1):
        for index in range(1, 4):
            assert refined[4 * k + index].start - k == pytest.approx(alone[index].start, abs=1e-9)
    # the whole clip's features give the same starts as the runs
    whole = refine.refined_starts(refine.features(audio, RATE), long, models)
    assert all(abs(whole[i] - refined[i].start) < 1e-9 for i in whole)


def test_gaps_between_segments_stay_where_they_are(rng):
    audio = np.concatenate([_vowel(0.3, rng), _quiet(0.1, rng), _hiss(0.3, rng)])
    segments = _segments(("AA", 0.0, 0.29), ("S", 0.41, 0.7))
    models = {"fricative": BoundaryModel("high_rise", search_s=0.03, penalty=0.0, offset_s=0.01)}
    assert refine_segments(audio, RATE, segments, models) == segments


def test_the_shipped_models_load_and_name_known_classes():
    models = boundary_models()
    assert models, "data/refine.toml holds no boundary models"
    classes = {"unitary", "diphthong", "glide", "liquid", "nasal", "fricative", "plosive", "affricate", "silence"}
    for key, model in models.items():
        assert set(key.split(">")) <= classes
        assert model.detector in refine.DETECTORS
        assert 0 <= model.search_s <= MAX_SHIFT_S + 1e-9 and abs(model.offset_s) <= MAX_SHIFT_S


def test_unknown_detectors_are_refused():
    with pytest.raises(ValueError, match="unknown boundary detector"):
        BoundaryModel("zero_crossings")


def test_the_boundary_median_is_numpys_to_the_bit():
    from usdface.speech.refine import _median

    rng = np.random.default_rng(11)
    for size in (*range(1, 40), 160, 161):
        values = rng.normal(0.0, 10.0, size)
        if size % 3 == 0:
            values = np.round(values)  # ties
        assert _median(values) == float(np.median(values))
    assert np.isnan(_median(np.array([1.0, np.nan, 2.0])))
