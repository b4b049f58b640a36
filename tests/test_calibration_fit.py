"""Fitting the speech calibration on small synthetic measurements with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from usdface.speech import calibrate, calibration, calibration_fit, refine
from usdface.speech.calibration import Calibration, StartModel
from usdface.speech.calibration_fit import Take
from usdface.speech.refine import HOP_S, BoundaryModel, boundary_limits, candidate_hops, pick_candidates
from usdface.speech.sphinx import FRAME_S, Phone
from usdface.track import PhonemeSegment, PhonemeTrack

RATE = 16000


def _rows(weights: tuple[float, ...], count: int, rng: np.random.Generator) -> list[tuple[tuple[float, ...], float]]:
    """(features, start error) rows whose error is exactly minus the linear model ``weights``."""
    rows = []
    for _ in range(count):
        features = tuple(float(x) for x in rng.integers(1, 15, 4))
        rows.append((features, -(weights[0] + sum(w * x for w, x in zip(weights[1:], features)))))
    return rows


def test_a_linear_start_model_is_recovered_and_gross_misses_do_not_pull_it():
    weights = (0.012, 0.0005, -0.0003, 0.0002, -0.0001)
    rng = np.random.default_rng(3)
    rows = _rows(weights, 60, rng)
    rows += [(features, error + 0.3) for features, error in _rows(weights, 4, rng)]  # four starts missed by 300 ms
    model = calibration_fit.start_model(rows)
    assert (model.intercept, model.previous_last_state, model.first_state, model.previous_frames, model.frames) == \
        pytest.approx(weights, abs=1e-5)


def test_few_starts_give_the_median_or_no_correction():
    rows = [((1.0, 2.0, 3.0, 4.0), error) for error in (-0.010, -0.012, -0.020, -0.011, -0.013)]
    assert calibration_fit.start_model(rows) == StartModel(0.012)
    assert calibration_fit.start_model(rows[:4]) == StartModel()
    rng = np.random.default_rng(4)
    many = _rows((0.01, 0.001, 0.0, 0.0, 0.0), 40, rng)
    assert calibration_fit.start_model(many, linear=False) == StartModel(round(float(np.median([-e for _, e in many])), 4))


def _track(spans: list[tuple[str, float, float]]) -> PhonemeTrack:
    return PhonemeTrack(tuple(PhonemeSegment(p, s, e) for p, s, e in spans), spans[-1][2], "tts")


def _take(engine: str, late: tuple[int, ...], audio: np.ndarray | None = None) -> Take:
    """SIL AA P AA M AA ... aligned late by ``late`` frames (10 ms; in turn at each start) on the truth's starts."""
    names = ["SIL"] + ["AA", "P", "AA", "M"] * 4 + ["SIL"]
    starts = [0] + [20 + 12 * i for i in range(len(names) - 1)]
    ends = starts[1:] + [starts[-1] + 20]
    aligned = [0] + [s + late[i % len(late)] for i, s in enumerate(starts[1:])]
    phones = tuple(Phone(n, s, e, 0.0) for n, s, e in zip(names, aligned, aligned[1:] + ends[-1:]))
    truth = _track([(n, s * FRAME_S, e * FRAME_S) for n, s, e in zip(names, starts, ends)])
    samples = np.zeros(int(truth.duration * RATE)) if audio is None else audio
    return Take(engine, "test", truth, phones, refine.features(samples, RATE))


def test_a_known_start_offset_is_recovered_per_class():
    models = calibration_fit.fit_start_models([_take("flite", (2,))] * 3)
    for phone_class in ("unitary", "plosive", "nasal"):
        assert models[phone_class].intercept == pytest.approx(-0.02, abs=1e-9)  # 20 ms late: move 20 ms earlier
    assert models["affricate"] == StartModel()  # no starts of that class


def test_stop_starts_are_fitted_only_on_the_engines_that_put_them_at_the_closure():
    models = calibration_fit.fit_start_models([_take("espeak-ng", (2,))] * 3)
    assert models["plosive"] == StartModel()
    assert models["unitary"].intercept == pytest.approx(-0.02, abs=1e-9)
    assert calibration_fit.fit_start_models([_take("espeak-ng", (2,))] * 3, ("espeak-ng",))["plosive"].intercept == pytest.approx(-0.02)


def test_matched_starts_skip_the_first_phone_and_unmatched_names():
    truth = _track([("SIL", 0.0, 0.1), ("AA", 0.1, 0.2), ("M", 0.2, 0.3), ("AA", 0.3, 0.4)])
    assert calibration_fit.matched_starts(["SIL", "AA", "N", "AA"], truth) == [(1, 0.1), (3, 0.3)]


def test_the_candidate_pick_takes_the_best_allowed_score_less_the_penalty():
    values = np.array([[1.0, 5.0, 6.0, 0.0], [1.0, 5.0, 6.0, 0.0]])
    times = np.array([[0.100, 0.110, 0.130, 0.140]] * 2)
    starts = np.array([0.100, 0.100])
    assert pick_candidates(values, times, starts, 0.0).tolist() == [0.130, 0.130]
    # 1 dB per 10 ms moved: 5 - 1 beats 6 - 3
    assert pick_candidates(values, times, starts, 1.0).tolist() == [0.110, 0.110]
    allowed = np.array([[True, False, False, True], [False, False, False, False]])
    assert pick_candidates(values, times, starts, 0.0, allowed).tolist() == [0.100, 0.100]  # none allowed: stays
    assert pick_candidates(np.array([[2.0, 2.0]]), np.array([[0.1, 0.2]]), np.array([0.15]), 0.0).tolist() == [0.1]


def test_candidates_stay_within_the_search_the_limits_and_the_features():
    feats = refine.features(np.zeros(int(0.2 * RATE)), RATE)
    segments = [PhonemeSegment("AA", 0.0, 0.05), PhonemeSegment("M", 0.05, 0.2)]
    low, high = boundary_limits(segments, 1)
    assert (low, high) == pytest.approx((0.0275, 0.08))
    hops = candidate_hops(feats, 0.05, low, high, 0.02)
    assert hops[0] * HOP_S >= low - 1e-9 and hops[-1] * HOP_S <= high + 1e-9
    assert hops[0] * HOP_S >= 0.03 - 1e-9 and hops[-1] * HOP_S <= 0.07 + 1e-9
    assert candidate_hops(feats, 0.19, 0.17, 0.25, 0.03)[-1] == feats.hops - 1
    assert candidate_hops(feats, 0.05, 0.06, 0.04, 0.02).size == 0


def _bursts() -> np.ndarray:
    """Tones where the _take truth says AA, quiet elsewhere."""
    take = _take("flite", (0,))
    t = np.arange(int(take.truth.duration * RATE)) / RATE
    tone = 0.3 * np.sin(2 * np.pi * 220 * t)
    loud = np.zeros(t.size, bool)
    for segment in take.truth.segments:
        if segment.phoneme == "AA":
            loud[int(segment.start * RATE): int(segment.end * RATE)] = True
    return np.where(loud, tone, 1e-4 * np.random.default_rng(5).standard_normal(t.size))


def test_the_refinement_fit_finds_vowel_onsets_and_keeps_its_limits():
    takes = [_take("flite", (0, 1, 2), _bursts())] * 2  # the aligner 0, 10 or 20 ms late
    models = calibration_fit.fit_refinement(takes, {})
    onset = models["unitary"]
    assert onset.detector != "none"
    assert set(models) <= {"unitary", "plosive", "nasal", "silence"}  # no pair has 80 boundaries
    segments = calibration_fit.corrected_segments(takes[0].phones, {})
    refined = refine.refine_segments(_bursts(), RATE, segments, models)
    raw_error, refined_error = [], []
    for index in refine.boundaries(segments):
        low, high = boundary_limits(segments, index)
        assert low - 1e-9 <= refined[index].start <= high + 1e-9
        true_start = takes[0].truth.segments[index].start
        raw_error.append(abs(segments[index].start - true_start))
        refined_error.append(abs(refined[index].start - true_start))
    assert max(refined_error) < 0.01 < max(raw_error)
    assert np.mean(refined_error) < np.mean(raw_error) / 2


def test_the_match_limits_lie_midway_between_right_and_wrong():
    assert calibration_fit.gap_limit([-0.4, -0.2], [-1.0, -np.inf]) == -0.7
    assert calibration_fit.gap_limit([-0.4], [-np.inf]) == -1.4
    right, wrong = [(-100.0, -50.0, 100)], [(-300.0, -50.0, 100), None]
    scores = calibration_fit.match_scores(right + wrong, 0.0)
    assert scores == [-0.5, -2.5, -np.inf]
    assert calibration_fit.match_limit(right, wrong, 0.0) == -1.5
    assert calibration_fit.match_limit(right, [None], 0.0) == -1.0


def test_a_calibration_is_fitted_from_clips_and_recordings():
    names = ["SIL"] + ["AA", "M"] * 6
    truth = _track([(n, 0.1 * i, 0.1 * (i + 1)) for i, n in enumerate(names)])
    recognised = tuple(Phone(n, 10 * i + (1 if i else 0), 10 * (i + 1) + 1, 0.0) for i, n in enumerate(names))  # 10 ms late
    right, wrong = (-100.0, -50.0, 100), (-300.0, -50.0, 100)  # match scores -0.5 and -2.5
    clips = [calibration_fit.Clip(-0.5, -2.0, right, wrong, truth, (), recognised),
             calibration_fit.Clip(-0.35, -np.inf, right, None, truth, (), recognised)]
    recordings = [calibration_fit.MatchTrial(-0.2, -1.0, right, None)]
    alignment = {"unitary": StartModel(0.006)}
    fitted = calibration_fit.fit_calibration(alignment, clips, [], [], recordings)
    assert fitted.start_models["alignment"] == alignment
    assert fitted.start_models["recognition"]["unitary"] == StartModel(-0.01)
    assert fitted.start_models["recognition"]["nasal"] == StartModel(-0.01)
    assert fitted.min_score_gap == fitted.confidence_centre == -0.75
    assert fitted.confidence_width == 0.1
    assert fitted.min_match_score == -1.5
    assert fitted.recognition_scale_power == calibration_fit.MATCH_POWER
    assert fitted.recognition_confidence == 1.0


def test_a_fitted_calibration_round_trips_through_the_reader(tmp_path):
    models = {"unitary": StartModel(0.006, 0.00053, -0.00003, -0.00071, 0.00058), "silence": StartModel(-0.0075)}
    fitted = Calibration(start_models={"alignment": models, "recognition": {"nasal": StartModel(0.017)}},
                         min_score_gap=-1.11, min_match_score=-0.68, recognition_scale_power=0.25,
                         confidence_centre=-1.11, confidence_width=0.64, recognition_confidence=0.68)
    path = tmp_path / "alignment.toml"
    path.write_text(calibrate.alignment_toml(fitted, "2026-01-01"))
    assert calibration.calibration(path) == fitted


def test_fitted_refinement_models_round_trip_through_the_reader(tmp_path):
    models = {"nasal": BoundaryModel("spectrum", 0.02, 0.01, 2.0, -0.003),
              "unitary>liquid": BoundaryModel("none", 0.02, 0.01, 1.0, -0.002)}
    path = tmp_path / "refine.toml"
    path.write_text(calibrate.refine_toml(models, "2026-01-01"))
    assert refine.boundary_models(path) == models


def test_the_shipped_calibration_parses_through_the_reader():
    shipped = calibration.calibration()
    for mode in ("alignment", "recognition"):
        assert set(shipped.start_models[mode]) == set(calibration_fit.CLASSES)
    assert shipped.recognition_scale_power == calibration_fit.MATCH_POWER
    assert 0 < shipped.confidence_width and 0 < shipped.recognition_confidence <= 1


def test_the_harvard_lists_are_ten_sentences_each():
    lists = calibrate.harvard_lists()
    assert sorted(lists) == [1, 2, 3, 4, 5]
    assert all(len(sentences) == 10 for sentences in lists.values())
    assert calibrate.sentences([1])[0] == "The birch canoe slid on the smooth planks."
