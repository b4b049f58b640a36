"""Measured corrections for pocketsphinx: phone start bias, match test, confidence.

pocketsphinx reports a phone's start on a 10 ms frame, early by a bias that
depends on the phone's class and on how the aligner spent its frames around
the boundary. Each class has a small linear model of the correction:

    correction = intercept
                 + previous_last_state * frames of the previous phone's last HMM state
                 + first_state * frames of this phone's first HMM state
                 + previous_frames * frames of the previous phone
                 + frames * frames of this phone

(frame counts capped so long pauses do not extrapolate; the correction is
capped at 40 ms). Recognised phones carry no states and use the intercept.
The numbers live in ``data/alignment.toml`` with how they were measured
(fitted by :mod:`usdface.speech.calibration_fit`; ``python -m
usdface.speech.calibrate`` measures and rewrites them).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from functools import cache
from pathlib import Path
from typing import Literal, get_args

from .. import phonemes
from .sphinx import FRAME_S, Phone

DATA_FILE = Path(__file__).resolve().parent / "data" / "alignment.toml"

Mode = Literal["alignment", "recognition"]

MIN_PHONE_S = 0.005  # a corrected phone keeps at least this much of its time
MAX_CORRECTION_S = 0.04
STATE_CAP_FRAMES = 15
PHONE_CAP_FRAMES = 30


@dataclass(frozen=True)
class StartModel:
    """Seconds to add to a phone's start, from the frames around its boundary."""

    intercept: float = 0.0
    previous_last_state: float = 0.0
    first_state: float = 0.0
    previous_frames: float = 0.0
    frames: float = 0.0

    @staticmethod
    def features(previous: Phone, phone: Phone) -> tuple[float, float, float, float]:
        """The capped frame counts the model weighs (same order as the weights after ``intercept``)."""
        return (
            float(min(previous.last_state, STATE_CAP_FRAMES)),
            float(min(phone.first_state, STATE_CAP_FRAMES)),
            float(min(previous.frames, PHONE_CAP_FRAMES)),
            float(min(phone.frames, PHONE_CAP_FRAMES)),
        )

    def correction(self, previous: Phone, phone: Phone) -> float:
        """The correction for the boundary between ``previous`` and ``phone``.

        >>> from usdface.speech.sphinx import Phone
        >>> StartModel(0.01, first_state=0.001).correction(Phone("SIL", 0, 10, 0), Phone("AA", 10, 20, 0, first_state=4))
        0.014
        """
        weights = (self.previous_last_state, self.first_state, self.previous_frames, self.frames)
        value = self.intercept + sum(w * x for w, x in zip(weights, self.features(previous, phone)))
        return max(-MAX_CORRECTION_S, min(MAX_CORRECTION_S, value))


@dataclass(frozen=True)
class Calibration:
    """The contents of the calibration data file."""

    start_models: dict[str, dict[str, StartModel]]
    min_score_gap: float
    min_match_score: float
    recognition_scale_power: float
    confidence_centre: float
    confidence_width: float
    recognition_confidence: float

    def phone_confidence(self, score_gap: float) -> float:
        """Confidence in an aligned phone from its score gap per frame (0..1).

        >>> round(calibration().phone_confidence(calibration().confidence_centre), 2)
        0.5
        """
        z = (score_gap - self.confidence_centre) / self.confidence_width
        return 1.0 / (1.0 + math.exp(-max(min(z, 50.0), -50.0)))


def _models(table: Mapping[str, Mapping[str, float]]) -> dict[str, StartModel]:
    known = {f.name for f in fields(StartModel)}
    return {name: StartModel(**{k: float(v) for k, v in values.items() if k in known}) for name, values in table.items()}


@cache
def calibration(path: Path = DATA_FILE) -> Calibration:
    """The calibration read from ``path`` (cached)."""
    with path.open("rb") as handle:
        data = tomllib.load(handle)
    return Calibration(
        start_models={mode: _models(data[mode]["start_correction"]) for mode in get_args(Mode)},
        min_score_gap=float(data["match"]["min_score_gap"]),
        min_match_score=float(data["match"]["min_match_score"]),
        recognition_scale_power=float(data["match"]["recognition_scale_power"]),
        confidence_centre=float(data["match"]["confidence_centre"]),
        confidence_width=float(data["match"]["confidence_width"]),
        recognition_confidence=float(data["recognition"]["confidence"]),
    )


def corrected_times(phones: Sequence[Phone], mode: Mode, offset: float = 0.0,
                    models: Mapping[str, StartModel] | None = None) -> list[tuple[float, float]]:
    """(start, end) seconds of decoded phones with the start bias removed.

    Each phone's start moves by its class's correction and the phone before
    it ends there; every phone keeps at least 5 ms, and the first start and
    the last end stay where the decoder put them. ``models`` overrides the
    calibration file's (``{}`` gives the raw decoder times).

    >>> from usdface.speech.sphinx import Phone
    >>> times = corrected_times([Phone("SIL", 0, 10, 0), Phone("AA", 10, 30, 0)], "alignment",
    ...                         models={"unitary": StartModel(0.02)})
    >>> [(round(start, 3), round(end, 3)) for start, end in times]
    [(0.0, 0.12), (0.12, 0.3)]
    """
    table = calibration().start_models[mode] if models is None else models
    starts = [p.start * FRAME_S for p in phones]
    ends = [p.end * FRAME_S for p in phones]
    for index in range(1, len(phones)):
        previous, phone = phones[index - 1], phones[index]
        if phone.start != previous.end:
            continue  # not contiguous: a gap stays a gap
        model = table.get(phonemes.phoneme_class(phone.phoneme).value)
        if model is None:
            continue
        low = starts[index - 1] + MIN_PHONE_S
        high = ends[index] - MIN_PHONE_S
        starts[index] = min(max(starts[index] + model.correction(previous, phone), low), max(high, low))
        ends[index - 1] = starts[index]
    return [(offset + s, offset + e) for s, e in zip(starts, ends)]
