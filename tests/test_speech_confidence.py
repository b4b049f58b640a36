"""Boundary confidence on real espeak-ng speech aligned by the real aligner, its data file and the review flag."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from usdface.errors import ConfigurationError
from usdface.speech import confidence, refine, synthesize
from usdface.speech.align import align_audio
from usdface.speech.audio import load_audio
from usdface.speech.calibration_fit import logistic_regression, matched_starts
from usdface.speech.confidence import FLAG_BELOW, ConfidenceModel, confidence_model, needs_review, read_model

SENTENCE = "The birch canoe slid on the smooth planks. Glue the sheet to the dark blue background."


@pytest.fixture(scope="module")
def spoken(tmp_path_factory):
    """An espeak-ng line on disk: (its engine's phone times, the audio, align_audio's track)."""
    wav = tmp_path_factory.mktemp("confidence") / "line.wav"
    truth = synthesize(SENTENCE, wav, engine="espeak-ng", voice="en-us")
    audio = load_audio(wav)
    return truth, audio, align_audio(audio, SENTENCE, workers=1)


def test_aligned_starts_carry_the_boundary_score(spoken):
    _, audio, track = spoken
    segments = list(track.segments)
    inner = refine.boundaries(segments)
    assert inner == list(range(1, len(segments)))
    assert all(0.0 < segments[i].confidence <= 1.0 for i in inner)
    assert len({segments[i].confidence for i in inner}) > len(inner) // 2  # a score per boundary, not per class
    measures = refine.boundary_measures(refine.features(audio.samples, audio.sample_rate), segments, segments)
    assert sorted(measures) == inner and all(len(m) == len(confidence.MEASURES) and np.isfinite(m).all() for m in measures.values())
    flagged = [needs_review(segments[i].confidence) for i in inner]
    assert 0 < sum(flagged) < 0.4 * len(inner)


def test_flagged_starts_are_the_ones_off_the_engine_times(spoken):
    truth, _, track = spoken
    pairs = matched_starts([s.phoneme for s in track.segments], truth)
    off = np.array([abs(track.segments[i].start - t) >= 0.02 for i, t in pairs])
    flagged = np.array([needs_review(track.segments[i].confidence) for i, _ in pairs])
    assert off.any() and flagged.any()
    assert off[flagged].mean() > 2 * off[~flagged].mean()


def test_the_score_moves_no_boundary(spoken):
    _, audio, track = spoken
    unrefined = [replace(s, confidence=1.0) for s in track.segments]
    scored = refine.refine_segments(audio.samples, audio.sample_rate, unrefined, {})
    other = refine.refine_segments(audio.samples, audio.sample_rate, unrefined, {}, ConfidenceModel(2.0, {"shift_ms": -1.0}))
    assert [(s.start, s.end) for s in scored] == [(s.start, s.end) for s in unrefined] == [(s.start, s.end) for s in other]
    assert scored == refine.refine_segments(audio.samples, audio.sample_rate, unrefined, {})  # deterministic
    intercept_alone = 1.0 / (1.0 + math.exp(-2.0))  # nothing moved (shift 0): the logistic of the intercept alone
    assert all(s.confidence == pytest.approx(intercept_alone, abs=1e-4) for s in other[1:])


def test_speech_synthesis_keeps_full_confidence(tmp_path):
    truth = synthesize("Glue the sheet.", tmp_path / "tts.wav", engine="espeak-ng")
    assert {s.confidence for s in truth.segments} == {1.0}


def test_the_shipped_model_loads():
    model = read_model(confidence.DATA_FILE)
    assert model == confidence_model()
    assert 0.0 < model.flag_below < 1.0
    assert set(model.weights) <= set(confidence.feature_names())
    assert any(name in model.weights for name in confidence.MEASURES)


def test_a_broken_model_file_is_a_configuration_error(tmp_path):
    path = tmp_path / "confidence.toml"
    path.write_text("[model]\nintercept = 1.0\nflag_below = 0.5\n[model.weights]\nloudness = 2.0\n")
    with pytest.raises(ConfigurationError, match="unknown inputs: loudness"):
        read_model(path)
    path.write_text("[model]\nintercept = 1.0\n")
    with pytest.raises(ConfigurationError, match="cannot read"):
        read_model(path)
    with pytest.raises(ConfigurationError):
        read_model(Path(tmp_path / "absent.toml"))


def test_needs_review_is_below_the_threshold():
    assert needs_review(FLAG_BELOW - 1e-6) and not needs_review(FLAG_BELOW) and not needs_review(1.0)
    assert needs_review(0.0)


def test_logistic_regression_recovers_a_known_model():
    rng = np.random.default_rng(3)
    inputs = np.c_[rng.normal(size=4000), rng.normal(5.0, 2.0, size=4000), np.ones(4000)]
    chance = 1 / (1 + np.exp(-(0.5 + 1.5 * inputs[:, 0] - 0.4 * inputs[:, 1])))
    labels = (rng.random(4000) < chance).astype(float)
    intercept, weights = logistic_regression(inputs, labels, l2=0.001)
    assert weights[0] == pytest.approx(1.5, abs=0.15) and weights[1] == pytest.approx(-0.4, abs=0.05)
    assert weights[2] == 0.0 and intercept == pytest.approx(0.5, abs=0.3)


def test_the_score_is_the_logistic_of_every_input_times_its_weight():
    model, rng = confidence_model(), np.random.default_rng(7)
    names = [p for p in ("AA", "M", "P", "S", "L", "W", "AY", "CH", "SIL", "N")]
    for _ in range(2000):
        previous, phoneme = rng.choice(names), rng.choice(names)
        measures = [float(v) for v in rng.choice([0.0, -0.0, 1.0, float(rng.normal(0, 20))], len(confidence.MEASURES))]
        inputs = confidence.features(previous, phoneme, measures)
        value = model.intercept + sum(model.weights.get(n, 0.0) * x for n, x in zip(confidence.feature_names(), inputs))
        assert model.score(previous, phoneme, measures) == 1.0 / (1.0 + math.exp(-max(min(value, 50.0), -50.0)))
    assert math.isnan(model.score("AA", "M", [math.nan] * len(confidence.MEASURES)))
