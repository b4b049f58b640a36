"""Fitting the speech calibration to measured speech whose true phone times are known.

Pure functions from measurements to parameters: the per-class start
correction of :mod:`usdface.speech.calibration`, the boundary models of
:mod:`usdface.speech.refine`, the boundary confidence of
:mod:`usdface.speech.confidence`, the English lip closures of
:mod:`usdface.speech.lip_closures` and the transcript match test's limits.
:mod:`usdface.speech.calibrate` measures TTS voices and writes what these
return into the data files; ``benchmarks/bench_speech_accuracy.py`` fits
them leaving one voice out.
"""

from __future__ import annotations

import difflib
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from .. import phonemes
from ..track import SILENCE, PhonemeSegment, PhonemeTrack
from ..visemes import viseme_set
from . import confidence, refine
from .align import scaled_gap
from .audio import SAMPLE_RATE
from .calibration import Calibration, StartModel, corrected_times
from .lip_closures import english_closures, english_ipa, release_class, release_context, silence_starts
from .sphinx import FRAME_S, Phone

CLASSES = tuple(c.value for c in phonemes.PhonemeClass)
# espeak-ng starts a stop or affricate at its release (the closure's silence
# ends the phone before), flite at its closure, as phonetic labelling does and
# as the lips need (P B M close at the closure). Starts of these classes are
# fitted on the engines of STOP_TRUTH_ENGINES only.
STOP_CLASSES = ("plosive", "affricate")
STOP_TRUTH_ENGINES = ("flite",)
# A start model needs MIN_ROWS starts (else no correction) and MIN_LINEAR_ROWS
# for a linear model (else the median); the refit leaves out the starts the
# first fit misses by more than OUTLIER_S.
MIN_ROWS = 5
MIN_LINEAR_ROWS = 30
OUTLIER_S = 0.05
# The refinement's search: detectors x context x search radius x penalty.
REFINE_CONTEXTS_S = (0.005, 0.01, 0.02)
REFINE_SEARCHES_S = (0.01, 0.02, 0.03)
REFINE_PENALTIES = (0.0, 0.5, 1.0, 2.0, 4.0)
REFINE_MIN_PAIR = 80  # boundaries a class pair needs for its own model (else its second class's)
# The detectors offered per class of the phone that starts at the boundary,
# from what marks its start: a stop's closure drops the energy, frication
# raises the high band, a nasal's murmur drops it, a vowel's onset raises the
# energy or the voicing band; any change shows in the spectrum.
REFINE_ALLOWED: dict[str, tuple[str, ...]] = {
    "plosive": ("energy_drop", "spectrum"), "affricate": ("energy_drop", "spectrum"),
    "fricative": ("high_rise", "spectrum"), "nasal": ("spectrum", "high_drop"), "silence": ("energy_drop",),
    "unitary": ("spectrum", "energy_rise", "low_rise"), "diphthong": ("spectrum", "energy_rise", "low_rise"),
    "liquid": ("spectrum",), "glide": ("spectrum",),
}
# A refinement's score per start: 1 within HIT_S of the truth, NEAR_WEIGHT
# more within NEAR_S; its offset is the median residual of the starts within
# OUTLIER_S.
HIT_S = 0.02
NEAR_S = 0.01
NEAR_WEIGHT = 0.3
# The boundary confidence: a start is off when it misses the truth by
# HIT_S or more; the logistic regression's L2 penalty on standardised
# inputs; the threshold flags this share of the fitting starts (held-out
# voices, flagged more where they differ from the fitting ones, stay under
# 15 %).
CONFIDENCE_L2 = 10.0
FLAG_SHARE = 0.12
CONFIDENCE_MIN_PAIR = 150  # fitting starts a class pair needs for its own weight
# The power of recognition's score per frame that the match test divides the
# score gap by (see usdface.speech.align.scaled_gap).
MATCH_POWER = 0.25

# Where the lips close. espeak-ng writes a stop's closure as silence before
# the stop's phoneme event (its synthesizer pauses, then marks the phoneme),
# so for the lips a stop after a phone starts where that silence starts:
# hops LIP_TRUTH_BELOW_DB under the loudest (their 99th percentile). Its
# voice variants leave a floor in the silence (30 to 75 dB down): at 25 dB
# the closures found last 40-43 ms in every voice, as in the plain voices,
# whose silence is digital; at the 35 dB of usdface.speech.rendering only
# 55-69 % of the +f2 and nyc+f4 closures are found. flite labels stops from
# their closure already. Lip closure is scored at CLOSED_FPS frames (Madsen-4
# ``closed``).
LIP_TRUTH_BELOW_DB = 25.0
CLOSED_FPS = 100
# The English closures' silence threshold is chosen among these (and none) by
# the mean closed F1 of the fitting voices; an end shift (class, context)
# needs MIN_RELEASE_CLOSURES closures, else it is 0, and moves the ends so
# that this share of them (one of RELEASE_SHARES, by the same F1) ends no
# earlier than the truth's: a half is the median.
CLOSURE_BELOW_DB_GRID = (20.0, 25.0, 30.0, 35.0, 40.0)
MIN_RELEASE_CLOSURES = 10
RELEASE_SHARES = (0.5, 0.6, 0.7)

Sums = tuple[float, float, int] | None  # alignment score, recognition score, frames; None: nothing aligned


@dataclass(frozen=True, eq=False)
class Take:
    """One sentence spoken by a TTS voice: the engine's phone times, the raw forced alignment, the refinement features."""

    engine: str
    voice: str
    truth: PhonemeTrack
    phones: tuple[Phone, ...]
    features: refine.Features
    # the audio's lip_closures.hop_levels, and the truth as the lips have it (lip_truth); None: the truth itself
    levels: np.ndarray | None = field(default=None, kw_only=True)
    lips: PhonemeTrack | None = field(default=None, kw_only=True)
    sample_rate: int = field(default=SAMPLE_RATE, kw_only=True)

    @property
    def speaker(self) -> str:
        return f"{self.engine} {self.voice}"

    @property
    def lip_track(self) -> PhonemeTrack:
        """The truth with its lip closures where the lips close (:func:`lip_truth`)."""
        return self.truth if self.lips is None else self.lips


@dataclass(frozen=True)
class MatchTrial:
    """The match test on one clip with its own transcript (right) and another clip's (wrong).

    Gaps are :func:`usdface.speech.align.score_gap` (``-inf`` where the wrong
    transcript did not align, ``nan`` where not measured), sums the score
    sums the match score is made of.
    """

    gap_right: float
    gap_wrong: float
    sums_right: Sums
    sums_wrong: Sums


@dataclass(frozen=True)
class Clip(MatchTrial):
    """A TTS sentence with its alignment, pocketsphinx's phone recognition and the match test."""

    truth: PhonemeTrack
    aligned: tuple[Phone, ...]
    recognised: tuple[Phone, ...]


def matched_starts(names: Sequence[str], truth: PhonemeTrack) -> list[tuple[int, float]]:
    """(index, true start) of each of ``names`` matched by name to the truth's phonemes.

    The first name and true starts at 0 are left out.

    >>> from usdface.track import PhonemeSegment, PhonemeTrack
    >>> segments = (PhonemeSegment("SIL", 0.0, 0.1), PhonemeSegment("AA", 0.1, 0.3), PhonemeSegment("M", 0.3, 0.4))
    >>> matched_starts(["SIL", "AA", "N"], PhonemeTrack(segments, 0.4, "tts"))
    [(1, 0.1)]
    """
    true = [(s.phoneme, s.start) for s in truth.segments]
    matcher = difflib.SequenceMatcher(None, list(names), [p for p, _ in true], autojunk=False)
    found = []
    for block in matcher.get_matching_blocks():
        for k in range(block.size):
            index, true_start = block.a + k, true[block.b + k][1]
            if true_start > 0 and index > 0:
                found.append((index, true_start))
    return found


def fitted_starts(take: Take, stop_engines: Sequence[str] = STOP_TRUTH_ENGINES) -> list[tuple[int, float]]:
    """The matched starts a fit may use: stop and affricate starts only from ``stop_engines``."""
    pairs = matched_starts([p.phoneme for p in take.phones], take.truth)
    if take.engine in stop_engines:
        return pairs
    return [(i, t) for i, t in pairs if phonemes.phoneme_class(take.phones[i].phoneme).value not in STOP_CLASSES]


def start_errors(phones: Sequence[Phone], pairs: Iterable[tuple[int, float]]) -> list[tuple[str, tuple[float, ...], float]]:
    """(class, :meth:`StartModel.features`, decoded start - true start) of each (index, true start) of ``pairs``."""
    return [(phonemes.phoneme_class(phones[i].phoneme).value, StartModel.features(phones[i - 1], phones[i]),
             phones[i].start * FRAME_S - true_start) for i, true_start in pairs]


def start_model(rows: Sequence[tuple[tuple[float, ...], float]], linear: bool = True) -> StartModel:
    """One class's start model from (features, start error) rows.

    No correction below MIN_ROWS rows; minus the median error below
    MIN_LINEAR_ROWS or when not ``linear``; else least squares of minus the
    error, refitted without the rows it misses by more than OUTLIER_S.

    >>> start_model([((0.0, 0.0, 0.0, 0.0), -0.01)] * 5)
    StartModel(intercept=0.01, previous_last_state=0.0, first_state=0.0, previous_frames=0.0, frames=0.0)
    """
    if len(rows) < MIN_ROWS:
        return StartModel()
    target = -np.array([e for _, e in rows])
    if not linear or len(rows) < MIN_LINEAR_ROWS:
        return StartModel(round(float(np.median(target)), 4))
    design = np.array([(1.0, *f) for f, _ in rows])
    weights = np.linalg.lstsq(design, target, rcond=None)[0]
    keep = np.abs(design @ weights - target) < OUTLIER_S
    weights = np.linalg.lstsq(design[keep], target[keep], rcond=None)[0]
    return StartModel(*(round(float(w), 5) for w in weights))


def class_start_models(errors: Iterable[tuple[str, tuple[float, ...], float]], linear: bool = True) -> dict[str, StartModel]:
    """Per phone class, :func:`start_model` of the ``errors`` (:func:`start_errors`) of that class."""
    samples: dict[str, list[tuple[tuple[float, ...], float]]] = defaultdict(list)
    for name, features, error in errors:
        samples[name].append((features, error))
    return {phone_class: start_model(samples.get(phone_class, []), linear) for phone_class in CLASSES}


def fit_start_models(takes: Iterable[Take], stop_engines: Sequence[str] = STOP_TRUTH_ENGINES) -> dict[str, StartModel]:
    """The alignment start correction: per class, the linear start model of the takes' :func:`fitted_starts`."""
    return class_start_models(e for take in takes for e in start_errors(take.phones, fitted_starts(take, stop_engines)))


def corrected_segments(phones: Sequence[Phone], models: Mapping[str, StartModel] | None) -> list[PhonemeSegment]:
    """Aligned ``phones`` as segments with the start correction ``models`` (None: the calibration file's; {}: raw)."""
    times = corrected_times(phones, "alignment", models=models)
    return [PhonemeSegment(p.phoneme, start, end) for p, (start, end) in zip(phones, times)]


@dataclass
class _Boundaries:
    """The training boundaries of one model key, with every detector's curve at the candidate hops."""

    engine: list[str] = field(default_factory=list)
    start: list[float] = field(default_factory=list)
    low: list[float] = field(default_factory=list)
    high: list[float] = field(default_factory=list)
    truth: list[float] = field(default_factory=list)
    candidates: list[np.ndarray] = field(default_factory=list)
    allowed: list[dict[float, np.ndarray]] = field(default_factory=list)
    curves: list[dict[tuple[str, float], np.ndarray]] = field(default_factory=list)


def _boundary_table(takes: Iterable[Take], start_models: Mapping[str, StartModel],
                    stop_engines: Sequence[str]) -> dict[str, _Boundaries]:
    radius = int(round(refine.MAX_SHIFT_S / refine.HOP_S))
    table: dict[str, _Boundaries] = {}
    for take in takes:
        segments = corrected_segments(take.phones, start_models)
        truth = dict(fitted_starts(take, stop_engines))
        feats = take.features
        curves = {(d, c): refine.detector_curve(feats, d, c) for d in refine.DETECTORS[1:] for c in REFINE_CONTEXTS_S}
        for index in refine.boundaries(segments):
            if index not in truth:
                continue
            start = segments[index].start
            low, high = refine.boundary_limits(segments, index)
            centre = int(round(start / refine.HOP_S))
            hops = np.arange(centre - radius, centre + radius + 1)
            allowed = {}
            for search in REFINE_SEARCHES_S:
                window = refine.candidate_hops(feats, start, low, high, search)
                allowed[search] = (hops >= window[0]) & (hops <= window[-1]) if window.size else np.zeros(hops.size, bool)
            clipped = np.clip(hops - feats.first_hop, 0, max(feats.hops - 1, 0))
            for key in refine.boundary_key(segments[index - 1], segments[index]):
                rows = table.setdefault(key, _Boundaries())
                rows.engine.append(take.engine)
                rows.start.append(start)
                rows.low.append(low)
                rows.high.append(high)
                rows.truth.append(truth[index])
                rows.candidates.append(hops * refine.HOP_S)
                rows.allowed.append(allowed)
                rows.curves.append({k: v[clipped] for k, v in curves.items()})
    return table


def _hits(placed: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Each start's score: 1 within HIT_S of the truth, plus NEAR_WEIGHT within NEAR_S."""
    error = np.abs(placed - truth)
    return (error < HIT_S) + NEAR_WEIGHT * (error < NEAR_S)


def _placed(target: np.ndarray, truth: np.ndarray, low: np.ndarray, high: np.ndarray) -> tuple[np.ndarray, float]:
    """The starts ``target`` moved by the median residual of those within OUTLIER_S (kept in their limits), and that offset."""
    residual = truth - target
    near = np.abs(residual) < OUTLIER_S
    offset = round(float(np.median(residual[near])), 3) if near.any() else 0.0
    return np.clip(target + offset, low, high), offset


def fit_refinement(takes: Iterable[Take], start_models: Mapping[str, StartModel],
                   stop_engines: Sequence[str] = STOP_TRUTH_ENGINES) -> dict[str, refine.BoundaryModel]:
    """Per boundary key, the detector, context, search radius and penalty (then the median offset) that best place starts.

    The score is the gain in starts within 20 ms (plus 0.3 per start within
    10 ms) over leaving the boundary where the start correction put it,
    averaged per engine so no engine outweighs another. A class pair gets its
    own model with at least REFINE_MIN_PAIR boundaries and a gain; a class
    without a gain gets ``"none"`` (left alone).
    """
    models: dict[str, refine.BoundaryModel] = {}
    for key, rows in _boundary_table(takes, start_models, stop_engines).items():
        if ">" in key and len(rows.start) < REFINE_MIN_PAIR:
            continue
        start, low, high, truth = (np.array(v) for v in (rows.start, rows.low, rows.high, rows.truth))
        candidates = np.stack(rows.candidates)
        allowed = {search: np.stack([a[search] for a in rows.allowed]) for search in REFINE_SEARCHES_S}
        engines = [np.array(rows.engine) == e for e in sorted(set(rows.engine))]
        base = _hits(start, truth)
        best = (1e-9, refine.BoundaryModel("none"))
        trials = [(refine.BoundaryModel("none"), start)]
        for detector in REFINE_ALLOWED.get(key.split(">")[-1], refine.DETECTORS[1:]):
            for context in REFINE_CONTEXTS_S:
                curve = np.stack([c[(detector, context)] for c in rows.curves])
                for search in REFINE_SEARCHES_S:
                    for penalty in REFINE_PENALTIES:
                        trials.append((refine.BoundaryModel(detector, search, context, penalty),
                                       refine.pick_candidates(curve, candidates, start, penalty, allowed[search])))
        for model, target in trials:
            where, offset = _placed(target, truth, low, high)
            gain = _hits(where, truth) - base
            value = float(np.mean([gain[e].mean() for e in engines]))
            if value > best[0] + 1e-9:
                best = (value, replace(model, offset_s=offset))
        _, chosen = best
        if ">" in key and chosen.detector == "none" and not chosen.offset_s:
            continue  # the class model serves this pair
        models[key] = chosen
    return models


def confidence_rows(takes: Iterable[Take], start_models: Mapping[str, StartModel],
                    models: Mapping[str, refine.BoundaryModel]) -> tuple[np.ndarray, np.ndarray]:
    """The confidence inputs (:func:`usdface.speech.confidence.features`) of every matched start of the takes, and whether it is off.

    Every engine's starts count, stops included: the confidence is of the
    start as the pipeline gives it (start correction, then refinement with
    ``models``), against each engine's own times.
    """
    inputs, off = [], []
    for take in takes:
        before = corrected_segments(take.phones, start_models)
        after = refine.moved_segments(before, refine.refined_starts(take.features, before, models))
        measures = refine.boundary_measures(take.features, before, after)
        for index, true_start in matched_starts([p.phoneme for p in take.phones], take.truth):
            if index in measures:
                inputs.append(confidence.features(after[index - 1].phoneme, after[index].phoneme, measures[index]))
                off.append(abs(after[index].start - true_start) >= HIT_S)
    return np.array(inputs, dtype=np.float64).reshape(-1, len(confidence.feature_names())), np.array(off, dtype=bool)


def logistic_regression(inputs: np.ndarray, labels: np.ndarray, l2: float = CONFIDENCE_L2) -> tuple[float, np.ndarray]:
    """Intercept and weights of the L2-penalised logistic regression of ``labels`` (0/1) on ``inputs`` (rows), by Newton's method.

    The penalty is on the inputs standardised to unit variance (constant
    inputs get no weight); the weights returned are for the inputs as given.

    >>> intercept, weights = logistic_regression(np.array([[0.0], [1.0], [2.0], [3.0]]), np.array([0, 0, 1, 1]), l2=0.0001)
    >>> bool(weights[0] > 5)
    True
    """
    mean, scale = inputs.mean(axis=0), inputs.std(axis=0)
    used = scale > 1e-12
    design = np.c_[np.ones(len(inputs)), (inputs[:, used] - mean[used]) / scale[used]]
    penalty = l2 * np.eye(design.shape[1])
    penalty[0, 0] = 0.0
    weights = np.zeros(design.shape[1])
    for _ in range(100):
        p = 1.0 / (1.0 + np.exp(-np.clip(design @ weights, -50, 50)))
        gradient = design.T @ (p - labels) + penalty @ weights
        hessian = (design * (p * (1 - p))[:, None]).T @ design + penalty
        step = np.linalg.solve(hessian, gradient)
        weights -= step
        if np.abs(step).max() < 1e-9:
            break
    raw = np.zeros(inputs.shape[1])
    raw[used] = weights[1:] / scale[used]
    return float(weights[0] - raw[used] @ mean[used]), raw


def fit_confidence(takes: Iterable[Take], start_models: Mapping[str, StartModel],
                   models: Mapping[str, refine.BoundaryModel], share: float = FLAG_SHARE) -> confidence.ConfidenceModel:
    """The boundary confidence: P(start within 20 ms) by logistic regression, flagged below the ``share`` quantile of the takes' scores."""
    inputs, off = confidence_rows(takes, start_models, models)
    names = confidence.feature_names()
    rare = [i for i, n in enumerate(names) if n.startswith("pair_") and inputs[:, i].sum() < CONFIDENCE_MIN_PAIR]
    inputs[:, rare] = 0.0  # a constant input gets no weight
    intercept, weights = logistic_regression(inputs, (~off).astype(np.float64))
    scores = 1.0 / (1.0 + np.exp(-np.clip(intercept + inputs @ weights, -50, 50)))
    return confidence.ConfidenceModel(round(intercept, 5), {n: round(float(w), 6) for n, w in zip(names, weights) if w},
                                      round(float(np.quantile(scores, share)), 4))


def phone_error_rate(truth: PhonemeTrack, recognised: Sequence[Phone]) -> tuple[float, float]:
    """Recognition's phone error rate against the truth's spoken phones, and the share of them it found (in order).

    >>> from usdface.speech.sphinx import Phone
    >>> truth = PhonemeTrack((PhonemeSegment("AA", 0.0, 0.1), PhonemeSegment("M", 0.1, 0.2)), 0.2, "tts")
    >>> phone_error_rate(truth, [Phone("AA", 0, 10, 0.0), Phone("N", 10, 20, 0.0)])
    (0.5, 0.5)
    """
    said = [s.phoneme for s in truth.speech()]
    heard = [p.phoneme for p in recognised if p.phoneme != SILENCE]
    row = list(range(len(heard) + 1))
    for i, x in enumerate(said, 1):
        previous, row[0] = row[0], i
        for j, y in enumerate(heard, 1):
            previous, row[j] = row[j], min(row[j] + 1, row[j - 1] + 1, previous + (x != y))
    matched = sum(b.size for b in difflib.SequenceMatcher(None, said, heard, autojunk=False).get_matching_blocks())
    return row[-1] / len(said), matched / len(said)


def match_scores(sums: Iterable[Sums], power: float = MATCH_POWER) -> list[float]:
    """Match scores (:func:`usdface.speech.align.scaled_gap`; -inf where nothing aligned)."""
    return [-np.inf if s is None else scaled_gap(*s, power) for s in sums]


def gap_limit(right: Sequence[float], wrong: Sequence[float]) -> float:
    """Midway between the lowest right and the highest finite wrong gap; 1 under the lowest right without a wrong one.

    >>> gap_limit([-0.5, -0.2], [-2.0, -float("inf")])
    -1.25
    """
    wrong = [w for w in wrong if np.isfinite(w)]
    return round((min(right) + max(wrong)) / 2, 2) if wrong else round(min(right) - 1, 2)


def match_limit(right: Sequence[Sums], wrong: Sequence[Sums], power: float = MATCH_POWER) -> float:
    """The match test's limit: midway between the lowest right and the highest wrong score; twice the lowest right without a wrong one."""
    right_scores, wrong_scores = match_scores(right, power), [w for w in match_scores(wrong, power) if np.isfinite(w)]
    if wrong_scores:
        return round((min(right_scores) + max(wrong_scores)) / 2, 2)
    return round(min(right_scores) * 2, 2)


def fit_calibration(alignment: Mapping[str, StartModel], flite: Sequence[Clip], espeak: Sequence[Clip],
                    long: Sequence[MatchTrial], recordings: Sequence[MatchTrial]) -> Calibration:
    """The calibration file's contents from the alignment start correction and the measured clips.

    The recognition start correction is the per-class median on ``flite``;
    the per-phone gap limit and confidence come from the gaps of ``flite``
    and ``recordings``, the match limit from the sums of all four; the
    recognised phones' confidence is the share of the true phones
    recognition finds in ``flite``.
    """
    recognition = class_start_models((e for c in flite for e in start_errors(
        c.recognised, matched_starts([p.phoneme for p in c.recognised], c.truth))), linear=False)
    gaps = [*flite, *recordings]
    right_gaps = [c.gap_right for c in gaps]
    threshold = gap_limit(right_gaps, [c.gap_wrong for c in gaps])
    trials = [*flite, *espeak, *long, *recordings]
    found = float(np.mean([phone_error_rate(c.truth, c.recognised)[1] for c in flite]))
    return Calibration(
        start_models={"alignment": dict(alignment), "recognition": recognition},
        min_score_gap=threshold,
        min_match_score=match_limit([t.sums_right for t in trials], [t.sums_wrong for t in trials]),
        recognition_scale_power=MATCH_POWER,
        confidence_centre=threshold,
        confidence_width=round(max(0.05, (float(np.median(right_gaps)) - threshold) / 4), 2),
        recognition_confidence=round(found, 2),
    )


def lip_truth(truth: PhonemeTrack, engine: str, levels: np.ndarray, sample_rate: int = SAMPLE_RATE) -> PhonemeTrack:
    """An engine's phone times with each espeak-ng stop after a phone starting where its closure's silence starts.

    See :data:`LIP_TRUTH_BELOW_DB`; ``levels`` are the audio's
    :func:`usdface.speech.lip_closures.hop_levels`. Other engines' truth is
    returned as it is.
    """
    if engine != "espeak-ng":
        return truth
    stops = {p for p in phonemes.inventory() if phonemes.phoneme_class(p).value in STOP_CLASSES}
    moved = silence_starts(truth.segments, levels, sample_rate, LIP_TRUTH_BELOW_DB, stops.__contains__)
    return replace(truth, segments=tuple(moved))


def closed_frames(segments: Sequence[PhonemeSegment], duration: float) -> np.ndarray:
    """Whether the lips are closed (Madsen-4 ``closed``) in each :data:`CLOSED_FPS` frame of ``duration`` seconds."""
    madsen = viseme_set("madsen4")
    times = (np.arange(int(duration * CLOSED_FPS)) + 0.5) / CLOSED_FPS
    if not segments:
        return np.zeros(times.size, dtype=bool)
    starts = np.array([s.start for s in segments])
    index = np.clip(np.searchsorted(starts, times, side="right") - 1, 0, len(segments) - 1)
    closed = np.array([madsen.phoneme_to_viseme.get(s.phoneme) == madsen.closed for s in segments])
    ends = np.array([s.end for s in segments])
    return closed[index] & (times < ends[index])


def closed_scores(pairs: Iterable[tuple[PhonemeTrack, Sequence[PhonemeSegment]]]) -> tuple[float, float]:
    """Closed recall and precision (%) of aligned segments against their truth, over all frames of ``pairs``."""
    truth_closed = ours_closed = both = 0
    for truth, ours in pairs:
        expected, found = closed_frames(truth.segments, truth.duration), closed_frames(ours, truth.duration)
        truth_closed, ours_closed, both = truth_closed + int(expected.sum()), ours_closed + int(found.sum()), both + int((expected & found).sum())
    return 100.0 * both / max(truth_closed, 1), 100.0 * both / max(ours_closed, 1)


def closed_f1(pairs: Iterable[tuple[PhonemeTrack, Sequence[PhonemeSegment]]]) -> float:
    """The closed class's F1 (%): recall and precision weighed alike."""
    recall, precision = closed_scores(pairs)
    return 2.0 * recall * precision / max(recall + precision, 1e-9)


def release_errors(pairs: Iterable[tuple[PhonemeTrack, Sequence[PhonemeSegment]]]) -> dict[tuple[str, str], list[float]]:
    """Signed end errors (ours - truth) of the matched English bilabial closures touching the next phone, per (class, context)."""
    found: dict[tuple[str, str], list[float]] = defaultdict(list)
    for truth, ours in pairs:
        ends = {s.start: s.end for s in truth.segments}
        for index, true_start in matched_starts([s.phoneme for s in ours], truth):
            segment = ours[index]
            if segment.is_silence or index + 1 >= len(ours) or abs(segment.end - ours[index + 1].start) > 1e-9:
                continue
            kind = release_class(english_ipa(segment.phoneme))
            if kind is not None:
                after = ours[index + 1]
                found[(kind, release_context(SILENCE if after.is_silence else english_ipa(after.phoneme)))].append(segment.end - ends[true_start])
    return found


def fit_english_closures(takes: Sequence[Take], refined: Mapping[int, Sequence[PhonemeSegment]]
                         ) -> tuple[float | None, float, dict[tuple[str, str], float]]:
    """:mod:`usdface.speech.lip_closures`' English silence threshold, end share and end shifts, fitted on ``takes``.

    ``refined`` holds each take's (by ``id``) refined segments. The
    threshold is the one of :data:`CLOSURE_BELOW_DB_GRID` (or none) whose
    closures give the best mean closed F1 over the takes' voices against
    :func:`lip_truth`; each (class, context) with at least
    :data:`MIN_RELEASE_CLOSURES` closures then ends later by the end error
    that a share of them reaches, the one of :data:`RELEASE_SHARES` with the
    best mean closed F1 (a half: minus the median end error).
    """
    voices = list(dict.fromkeys(t.speaker for t in takes))

    def placed(segments: Mapping[int, Sequence[PhonemeSegment]], below_db: float | None,
               shifts: Mapping[tuple[str, str], float]) -> dict[int, list[PhonemeSegment]]:
        return {id(t): english_closures(segments[id(t)], _levels(t), t.sample_rate, below_db, shifts) for t in takes}

    def score(segments: Mapping[int, Sequence[PhonemeSegment]]) -> float:
        return float(np.mean([closed_f1((t.lip_track, segments[id(t)]) for t in takes if t.speaker == v) for v in voices]))

    below_db = max((None, *CLOSURE_BELOW_DB_GRID), key=lambda db: score(placed(refined, db, {})))
    started = placed(refined, below_db, {})
    errors = {key: values for key, values in sorted(release_errors((t.lip_track, started[id(t)]) for t in takes).items())
              if len(values) >= MIN_RELEASE_CLOSURES}
    candidates = {share: {key: -float(np.quantile(values, 1.0 - share)) for key, values in errors.items()} for share in RELEASE_SHARES}
    share = max(RELEASE_SHARES, key=lambda s: score(placed(started, None, candidates[s])))
    return below_db, share, candidates[share]


def _levels(take: Take) -> np.ndarray:
    if take.levels is None:
        raise ValueError(f"the take of {take.speaker} has no audio levels to place lip closures by")
    return take.levels
