"""Acoustic refinement of aligned phone boundaries.

The forced aligner places boundaries on a 10 ms frame and through an
acoustic model; the audio itself marks most boundaries more sharply: a stop's
closure is an energy drop and its release a rise, frication begins with a
rise of the high band, voicing with a rise of the low band, and every change
of phone is a change of spectrum. :func:`refine_segments` looks at each
boundary between two phones within a few tens of milliseconds of where the
aligner put it, on a 2.5 ms hop, and moves it to the strongest such change
(weighed against the distance moved), then adds a measured offset.

What is looked for depends on the class of the phone that starts at the
boundary (:class:`BoundaryModel`, one per class, in ``data/refine.toml``,
fitted by :mod:`usdface.speech.calibrate` on TTS voices whose own phone
times are the truth). A boundary never moves more than
:data:`MAX_SHIFT_S`, and never past the midpoint to either neighbouring
boundary, so the order of the phones is kept and each phone keeps at least
:data:`MIN_PHONE_S` unless it was shorter to begin with.

Each boundary is then scored (:mod:`usdface.speech.confidence`) from what
refinement saw there (:func:`boundary_measures`): a low confidence is where
a person should look.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from functools import cache
from pathlib import Path

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from .. import phonemes
from ..track import PhonemeSegment
from .confidence import ConfidenceModel, confidence_model

DATA_FILE = Path(__file__).resolve().parent / "data" / "refine.toml"

HOP_S = 0.0025
WINDOW_S = 0.01
SAMPLE_RATE = 16000
MAX_SHIFT_S = 0.03
# Boundaries are refined in runs of at most BLOCK_S, each from the features of
# its span and MARGIN_S either side (more than any search plus context), so
# time and memory stay linear in the audio and nothing far away matters.
BLOCK_S = 10.0
MARGIN_S = 0.25
MIN_PHONE_S = 0.005
PENALTY_STEP_S = 0.01  # a model's movement penalty is per this much movement
HIGH_HZ = 3500.0
LOW_HZ = 400.0
_TOTAL = 16  # 16 log bands; in _band_masks the total, high and low band follow them
# boundary_measures: the spectrum's context, the span read around a boundary
# (within MARGIN_S less the longest context), the reach of "nearby", the
# length of the levels either side, and the durations' floor and scale.
SPECTRUM_CONTEXT_S = 0.01
LOCAL_S = 0.2
NEARBY_S = 0.03
LEVEL_S = 0.02
MIN_DURATION_S = 0.005
TYPICAL_DURATION_S = 0.08
DETECTORS = ("none", "spectrum", "energy_rise", "energy_drop", "high_rise", "high_drop", "low_rise", "low_drop")


@dataclass(frozen=True)
class BoundaryModel:
    """How the boundary before a phone of one class is refined.

    ``detector`` names the change looked for (one of :data:`DETECTORS`;
    ``"none"`` only adds the offset), ``context_s`` the length averaged on
    each side of a candidate time, ``search_s`` how far from the aligner's
    boundary candidates lie, ``penalty`` the detector units (dB) one 10 ms
    of movement costs, and ``offset_s`` the seconds added after.
    """

    detector: str = "none"
    search_s: float = 0.02
    context_s: float = 0.01
    penalty: float = 1.0
    offset_s: float = 0.0

    def __post_init__(self) -> None:
        if self.detector not in DETECTORS:
            raise ValueError(f"unknown boundary detector {self.detector!r}: expected one of {', '.join(DETECTORS)}")


@dataclass(frozen=True)
class Features:
    """Per 2.5 ms hop of (part of) a clip: log band energies (dB) and the total, high- and low-band levels.

    Row ``i`` is the hop centred on ``(first_hop + i) * HOP_S`` seconds.
    """

    bands: np.ndarray  # (hops, bands)
    energy: np.ndarray
    high: np.ndarray
    low: np.ndarray
    first_hop: int = 0

    @property
    def hops(self) -> int:
        return int(self.energy.size)


def features(samples: np.ndarray, sample_rate: int = SAMPLE_RATE, start_s: float = 0.0,
             end_s: float | None = None) -> Features:
    """The refinement features of mono float ``samples`` from ``start_s`` to ``end_s`` seconds (default: all).

    Hops lie on one grid for the whole clip (hop ``k`` centred on
    ``k * HOP_S`` seconds), so a part's features are the whole clip's rows.
    Levels are relative to the part's loudest hop, so they do not depend on
    the recording level (the detectors take differences, so nor on the part).
    """
    samples = np.asarray(samples).reshape(-1)  # only the part's samples are copied (to float64) below
    hop = max(int(round(HOP_S * sample_rate)), 1)
    width = max(int(round(WINDOW_S * sample_rate)), 8)
    duration = samples.size / sample_rate
    first = max(int(math.floor(max(start_s, 0.0) / HOP_S)), 0)
    last = int(math.ceil(samples.size / hop)) if end_s is None else int(math.ceil(min(end_s, duration) / HOP_S))
    count = max(last - first + 1, 0)
    origin = first * hop - width // 2  # the first frame's first sample
    lo, hi = max(origin, 0), min(origin + count * hop + width, samples.size)
    padded = np.zeros(count * hop + width)
    if hi > lo:
        padded[lo - origin: hi - origin] = samples[lo:hi]
    frames = sliding_window_view(padded, width)[::hop][:count] * np.hanning(width)
    size = 1 << (width - 1).bit_length()
    spectrum = np.fft.rfft(frames, size, axis=1)
    power = spectrum.real ** 2 + spectrum.imag ** 2 + 1e-12
    # One product sums every band: the 16 bands, the total, the high and the low band.
    sums = power @ _band_masks(size, sample_rate)
    levels = 10.0 * np.log10(sums + 1e-10)
    levels -= float(levels[:, _TOTAL].max()) if count else 0.0
    return Features(bands=levels[:, :_TOTAL], energy=levels[:, _TOTAL], high=levels[:, _TOTAL + 1],
                    low=levels[:, _TOTAL + 2], first_hop=first)


@cache
def _band_masks(size: int, sample_rate: int) -> np.ndarray:
    """(size // 2 + 1, 19) ones and zeros: which FFT bins make each band, the total, the high and the low band."""
    frequencies = np.fft.rfftfreq(size, 1.0 / sample_rate)
    edges = np.geomspace(100.0, min(7600.0, sample_rate / 2 - 1), _TOTAL + 1)
    masks = [(frequencies >= a) & (frequencies < b) for a, b in zip(edges, edges[1:])]
    masks += [np.ones(frequencies.size, bool), frequencies >= HIGH_HZ, (frequencies >= 60.0) & (frequencies < LOW_HZ)]
    matrix = np.stack(masks, axis=1).astype(np.float64)
    matrix.setflags(write=False)
    return matrix


def _window_means(values: np.ndarray, context: int) -> tuple[np.ndarray, np.ndarray]:
    """Mean of ``values`` over the ``context`` hops before and from each hop (edges repeat)."""
    padded = np.concatenate([np.repeat(values[:1], context, axis=0), values, np.repeat(values[-1:], context, axis=0)])
    sums = np.concatenate([np.zeros((1, *values.shape[1:])), np.cumsum(padded, axis=0)])
    hops = np.arange(values.shape[0]) + context
    before = (sums[hops] - sums[hops - context]) / context
    after = (sums[hops + context] - sums[hops]) / context
    return before, after


def detector_curve(feats: Features, detector: str, context_s: float) -> np.ndarray:
    """How strongly each hop looks like the start of the change ``detector`` names (dB; larger is stronger)."""
    if feats.hops == 0 or detector == "none":
        return np.zeros(feats.hops)
    context = max(int(round(context_s / HOP_S)), 1)
    if detector == "spectrum":
        before, after = _window_means(feats.bands, context)
        return np.sqrt(np.mean((after - before) ** 2, axis=1))
    name, direction = detector.rsplit("_", 1)
    before, after = _window_means({"energy": feats.energy, "high": feats.high, "low": feats.low}[name], context)
    change = after - before
    return change if direction == "rise" else -change


def _load_models(path: Path) -> dict[str, BoundaryModel]:
    with path.open("rb") as handle:
        data = tomllib.load(handle)
    models = {}
    for name, values in data.get("boundary", {}).items():
        models[name] = BoundaryModel(
            detector=str(values.get("detector", "none")),
            search_s=float(values.get("search_ms", 20.0)) / 1000,
            context_s=float(values.get("context_ms", 10.0)) / 1000,
            penalty=float(values.get("penalty", 1.0)),
            offset_s=float(values.get("offset_ms", 0.0)) / 1000,
        )
    return models


@cache
def boundary_models(path: Path = DATA_FILE) -> dict[str, BoundaryModel]:
    """The per-class boundary models of ``path`` (cached); none when the file is absent."""
    return _load_models(path) if path.is_file() else {}


def boundaries(segments: Sequence[PhonemeSegment]) -> list[int]:
    """Indices of the segments whose start is a boundary refinement may move (contiguous with the one before)."""
    return [i for i in range(1, len(segments)) if abs(segments[i].start - segments[i - 1].end) < 1e-9]


def boundary_limits(segments: Sequence[PhonemeSegment], index: int) -> tuple[float, float]:
    """The range the start of ``segments[index]`` may move in: its cell between the neighbouring boundaries.

    At most :data:`MAX_SHIFT_S` either way, and short of the midpoints to the
    previous segment's start and this segment's end by half of
    :data:`MIN_PHONE_S`.

    >>> boundary_limits([PhonemeSegment("AA", 0.0, 0.05), PhonemeSegment("M", 0.05, 0.08)], 1)
    (0.0275, 0.0625)
    """
    start = segments[index].start
    previous = segments[index - 1].start
    following = segments[index].end
    low = max(start - MAX_SHIFT_S, (previous + start) / 2 + MIN_PHONE_S / 2)
    high = min(start + MAX_SHIFT_S, (start + following) / 2 - MIN_PHONE_S / 2)
    return min(low, start), max(high, start)


def boundary_key(previous: PhonemeSegment, segment: PhonemeSegment) -> tuple[str, str]:
    """The model names for the boundary between two segments: ``"<previous class>><class>"``, then ``"<class>"``.

    >>> boundary_key(PhonemeSegment("AA", 0.0, 0.1), PhonemeSegment("M", 0.1, 0.2))
    ('unitary>nasal', 'nasal')
    """
    before = phonemes.phoneme_class(previous.phoneme).value
    after = phonemes.phoneme_class(segment.phoneme).value
    return f"{before}>{after}", after


def candidate_hops(feats: Features, start: float, low: float, high: float, search_s: float) -> np.ndarray:
    """The hops a boundary at ``start`` may move to: within ``search_s`` of it, ``low`` to ``high`` and inside ``feats``.

    >>> feats = features(np.zeros(1600))
    >>> candidate_hops(feats, 0.05, 0.045, 0.06, 0.01).tolist()
    [18, 19, 20, 21, 22, 23, 24]
    """
    first = max(int(math.ceil((max(start - search_s, low)) / HOP_S - 1e-9)), feats.first_hop)
    last = min(int(math.floor((min(start + search_s, high)) / HOP_S + 1e-9)), feats.first_hop + feats.hops - 1)
    return np.arange(first, last + 1)


def pick_candidates(values: np.ndarray, times: np.ndarray, starts: np.ndarray, penalty: float,
                    allowed: np.ndarray | None = None) -> np.ndarray:
    """Per boundary (row), the candidate time whose detector value less the movement penalty is largest.

    ``values`` and ``times`` are (boundaries, candidates), ``starts`` where
    each boundary lies now; ``penalty`` is charged per :data:`PENALTY_STEP_S`
    moved. Only the ``allowed`` candidates count (default: all); a boundary
    with none keeps its start. Ties go to the earliest candidate.

    >>> pick_candidates(np.array([[0.0, 3.0, 2.5]]), np.array([[0.1, 0.11, 0.12]]), np.array([0.1]), 0.0).tolist()
    [0.11]
    """
    distance = np.abs(times - starts[:, None])
    score = values - penalty * distance / PENALTY_STEP_S
    if allowed is not None:
        score = np.where(allowed, score, -np.inf)
    pick = np.argmax(score, axis=1)
    rows = np.arange(pick.size)
    return np.where(np.isfinite(score[rows, pick]), times[rows, pick], starts)


def _model_for(previous: PhonemeSegment, segment: PhonemeSegment, models: Mapping[str, BoundaryModel]) -> BoundaryModel | None:
    pair, single = boundary_key(previous, segment)
    return models.get(pair) or models.get(single)


def refined_starts(feats: Features, segments: Sequence[PhonemeSegment], models: Mapping[str, BoundaryModel],
                   indices: Sequence[int] | None = None) -> dict[int, float]:
    """The new start of every movable segment (or of those of ``indices``), by index (see :func:`refine_segments`)."""
    curves: dict[tuple[str, float], np.ndarray] = {}
    moved: dict[int, float] = {}
    for index in boundaries(segments) if indices is None else indices:
        model = _model_for(segments[index - 1], segments[index], models)
        if model is None:
            continue
        start = segments[index].start
        low, high = boundary_limits(segments, index)
        target = start
        if model.detector != "none" and feats.hops:
            key = (model.detector, model.context_s)
            if key not in curves:
                curves[key] = detector_curve(feats, model.detector, model.context_s)
            hops = candidate_hops(feats, start, low, high, model.search_s)
            if hops.size:
                values = curves[key][hops - feats.first_hop]
                target = float(pick_candidates(values[None], (hops * HOP_S)[None], np.array([start]), model.penalty)[0])
        moved[index] = min(max(target + model.offset_s, low), high)
    return moved


def _blocks(segments: Sequence[PhonemeSegment]) -> list[list[int]]:
    """The movable boundaries in runs spanning at most BLOCK_S, each refined from the features of its own span."""
    blocks: list[list[int]] = []
    for index in boundaries(segments):
        if blocks and segments[index].start - segments[blocks[-1][0]].start <= BLOCK_S:
            blocks[-1].append(index)
        else:
            blocks.append([index])
    return blocks


def _block_features(samples: np.ndarray, sample_rate: int, segments: Sequence[PhonemeSegment], block: list[int]) -> Features:
    return features(samples, sample_rate, segments[block[0]].start - MARGIN_S, segments[block[-1]].start + MARGIN_S)


def refine_segments(samples: np.ndarray, sample_rate: int, segments: Sequence[PhonemeSegment],
                    models: Mapping[str, BoundaryModel] | None = None,
                    confidence: ConfidenceModel | None = None) -> list[PhonemeSegment]:
    """``segments`` with each boundary between two contiguous phones moved to where the audio marks it, and scored.

    ``samples`` is the whole clip the segments' times refer to (mono float,
    any rate). Each boundary moves by at most :data:`MAX_SHIFT_S` and stays
    in its cell (halfway to the neighbouring boundaries), so the segments
    keep their order; the first start, the last end and gaps between
    segments stay where they are. ``models`` overrides the data file's per
    class models (``{}`` leaves every boundary alone). The result depends
    only on the arguments.

    >>> from usdface.track import PhonemeSegment
    >>> quiet = np.zeros(16000, dtype=np.float32)
    >>> segments = [PhonemeSegment("SIL", 0.0, 0.5), PhonemeSegment("AA", 0.5, 1.0)]
    >>> [s.start for s in refine_segments(quiet, 16000, segments, {})]
    [0.0, 0.5]
    """
    models = boundary_models() if models is None else models
    scorer = confidence_model() if confidence is None else confidence
    segments = list(segments)
    if len(segments) < 2:
        return segments
    moved: dict[int, float] = {}
    blocks = [(block, _block_features(samples, sample_rate, segments, block)) for block in _blocks(segments)]
    for block, feats in blocks:
        moved.update(refined_starts(feats, segments, models, block))
    result = moved_segments(segments, moved)
    for block, feats in blocks:
        for index, measures in boundary_measures(feats, segments, result, block).items():
            score = scorer.score(result[index - 1].phoneme, result[index].phoneme, measures)
            result[index] = replace(result[index], confidence=round(score, 4))
    return result


def moved_segments(segments: Sequence[PhonemeSegment], starts: Mapping[int, float]) -> list[PhonemeSegment]:
    """``segments`` with the start of each segment of ``starts`` (by index) moved, and the previous one's end with it."""
    result = list(segments)
    for index, start in starts.items():
        result[index] = replace(result[index], start=start)
        result[index - 1] = replace(result[index - 1], end=start)
    return result


def boundary_measures(feats: Features, before: Sequence[PhonemeSegment], after: Sequence[PhonemeSegment],
                      indices: Sequence[int] | None = None) -> dict[int, tuple[float, ...]]:
    """The :data:`usdface.speech.confidence.MEASURES` of each boundary (or of ``indices``), by index.

    ``before`` are the segments as the aligner gave them, ``after`` as
    refinement left them. Only the features within :data:`LOCAL_S` (plus the
    spectrum's context) of a boundary count, so a block's features and the
    whole clip's give the same measures.
    """
    curve = detector_curve(feats, "spectrum", SPECTRUM_CONTEXT_S)
    local, near, level = (int(round(s / HOP_S)) for s in (LOCAL_S, NEARBY_S, LEVEL_S))
    last = feats.hops - 1
    result: dict[int, tuple[float, ...]] = {}
    if last < 0:
        return result
    for index in boundaries(before) if indices is None else indices:
        start, aligned = after[index].start, before[index].start
        hop = min(max(int(round(start / HOP_S)) - feats.first_hop, 0), last)
        hop0 = min(max(int(round(aligned / HOP_S)) - feats.first_hop, 0), last)
        window = slice(max(hop - local, 0), hop + local + 1)
        typical = _median(curve[window])
        loudest = float(feats.energy[window].max())
        rise = feats.energy[hop: hop + level]
        fall = feats.energy[max(hop - level, 0): hop]
        low, high = boundary_limits(before, index)
        result[index] = (
            abs(start - aligned) * 1000,
            float(curve[max(hop - 2, 0): hop + 3].max()) - typical,
            float(curve[max(hop0 - 2, 0): hop0 + 3].max()) - typical,
            float(curve[max(hop - near, 0): hop + near + 1].max()) - typical,
            float(feats.energy[hop]) - loudest,
            (float(rise.mean()) if rise.size else float(feats.energy[hop]))
            - (float(fall.mean()) if fall.size else float(feats.energy[hop])),
            max(min(start - low, high - start), 0.0) * 1000,
            _log_duration(after[index - 1]),
            _log_duration(after[index]),
        )
    return result


def _median(values: np.ndarray) -> float:
    """``np.median`` of a 1-D array, to the bit, by one partial sort (a few times faster on a boundary's 161 values)."""
    size = values.size
    if size == 0 or np.isnan(values).any():
        return float(np.median(values))
    middle = size // 2
    if size % 2:
        return float(np.partition(values, middle)[middle])
    part = np.partition(values, (middle - 1, middle))
    return float((part[middle - 1] + part[middle]) / 2.0)


def _log_duration(segment: PhonemeSegment) -> float:
    return math.log(max(segment.duration, MIN_DURATION_S) / TYPICAL_DURATION_S)
