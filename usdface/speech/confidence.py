"""Boundary confidence: how likely an aligned phone's start is within 20 ms of where it was said.

Each boundary between two aligned phones is described by a few measures
(:data:`MEASURES`, taken by :func:`usdface.speech.refine.boundary_measures`:
how far the acoustic refinement moved it, how sharply the spectrum changes
there and nearby, the level and its jump, the room left in its cell, the two
phones' durations) and by the classes of the phones either side (each class
of the phone that starts there weighing the measures its own way). A logistic
regression of these (:class:`ConfidenceModel`, fitted by
:func:`usdface.speech.calibration_fit.fit_confidence` on TTS voices whose own
phone times are the truth, stored in ``data/confidence.toml`` by
:mod:`usdface.speech.calibrate`) gives the probability that the start is
within 20 ms. A start under :data:`FLAG_BELOW` is one a person should look
at (:func:`needs_review`).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cache, cached_property
from pathlib import Path

from .. import phonemes
from ..errors import ConfigurationError

DATA_FILE = Path(__file__).resolve().parent / "data" / "confidence.toml"

# The measures of one boundary, in the order boundary_measures gives them.
MEASURES = (
    "shift_ms",            # how far the refinement moved the aligner's boundary (magnitude)
    "change_db",           # spectral change at the boundary over the typical change around it
    "aligner_change_db",   # the same where the aligner (after the start correction) put it
    "nearby_change_db",    # the strongest spectral change within 30 ms, over the typical one
    "level_db",            # the level at the boundary under the loudest within 0.2 s
    "level_jump_db",       # the level over 20 ms after the boundary less that over 20 ms before
    "room_ms",             # the distance to the nearer limit of the boundary's cell
    "previous_log_duration",  # ln(the previous phone's duration / 80 ms), durations at least 5 ms
    "log_duration",        # ln(this phone's duration / 80 ms)
)
CLASSES = tuple(c.value for c in phonemes.PhonemeClass)


PAIRS = tuple(f"{a}>{b}" for a in CLASSES for b in CLASSES)


@cache
def feature_names() -> tuple[str, ...]:
    """The names of the model's inputs.

    The measures; indicators of the previous phone's class, this one's and
    the pair; and each measure again for each class of this phone
    (``"<measure>*<class>"``: the measure where this phone is of the class,
    else 0), so each class can weigh a measure its own way.
    """
    return (*MEASURES, *(f"previous_{c}" for c in CLASSES), *(f"class_{c}" for c in CLASSES), *(f"pair_{p}" for p in PAIRS),
            *(f"{m}*{c}" for c in CLASSES for m in MEASURES))


def features(previous: str, phoneme: str, measures: Sequence[float]) -> list[float]:
    """The model's inputs for the boundary between phonemes ``previous`` and ``phoneme`` with ``measures``.

    >>> len(features("AA", "M", [0.0] * len(MEASURES))) == len(feature_names())
    True
    """
    before = phonemes.phoneme_class(previous).value
    after = phonemes.phoneme_class(phoneme).value
    pair = f"{before}>{after}"
    values = [float(m) for m in measures]
    return [*values, *(float(c == before) for c in CLASSES), *(float(c == after) for c in CLASSES),
            *(float(p == pair) for p in PAIRS), *(v if c == after else 0.0 for c in CLASSES for v in values)]


@dataclass(frozen=True)
class ConfidenceModel:
    """A logistic regression of the probability that a start is within 20 ms.

    ``weights`` by :func:`feature_names` (absent ones weigh 0);
    ``flag_below`` is the score under which a start is flagged.
    """

    intercept: float = 0.0
    weights: Mapping[str, float] = field(default_factory=dict)
    flag_below: float = 0.0

    def score(self, previous: str, phoneme: str, measures: Sequence[float]) -> float:
        """The probability-like confidence (0..1) of the start of ``phoneme`` after ``previous``.

        >>> ConfidenceModel(0.0, {"shift_ms": -1.0}).score("AA", "M", [0.0] * len(MEASURES))
        0.5
        """
        values = [float(m) for m in measures]
        if not all(map(math.isfinite, values)):
            total = sum(self.weights.get(n, 0.0) * x for n, x in zip(feature_names(), features(previous, phoneme, values)))
        else:
            total = self._weighted_sum(phonemes.phoneme_class(previous).value, phonemes.phoneme_class(phoneme).value, values)
        value = self.intercept + total
        return 1.0 / (1.0 + math.exp(-max(min(value, 50.0), -50.0)))

    def _weighted_sum(self, before: str, after: str, values: Sequence[float]) -> float:
        """The weighted sum of :func:`features` for finite ``values``, term by term in its order, leaving out inputs of weight 0.

        An input of weight 0 adds 0 to the sum, and the others are added in
        the same order, so the sum is the same to the bit.
        """
        total = 0.0
        weights, per_class = self._measure_weights
        for weight, value in zip(weights, values):
            if weight:
                total += weight * value
        for name in (f"previous_{before}", f"class_{after}", f"pair_{before}>{after}"):
            weight = self.weights.get(name, 0.0)
            if weight:
                total += weight
        for weight, value in zip(per_class[after], values):
            if weight:
                total += weight * value
        return total

    @cached_property
    def _measure_weights(self) -> tuple[tuple[float, ...], dict[str, tuple[float, ...]]]:
        """The weights of the measures, and per class of the phone that starts there, of ``"<measure>*<class>"``."""
        return (tuple(self.weights.get(m, 0.0) for m in MEASURES),
                {c: tuple(self.weights.get(f"{m}*{c}", 0.0) for m in MEASURES) for c in CLASSES})


def read_model(path: Path) -> ConfidenceModel:
    """The model of a confidence data file; :class:`ConfigurationError` when it is missing, malformed or names unknown inputs."""
    try:
        with path.open("rb") as handle:
            model = tomllib.load(handle)["model"]
        weights = {str(k): float(v) for k, v in model.get("weights", {}).items()}
        result = ConfidenceModel(float(model["intercept"]), weights, float(model["flag_below"]))
    except (OSError, tomllib.TOMLDecodeError, KeyError, TypeError, ValueError, AttributeError) as error:
        raise ConfigurationError(f"cannot read the boundary confidence model {path.name}: {error}") from error
    unknown = sorted(set(weights) - set(feature_names()))
    if unknown:
        raise ConfigurationError(f"the boundary confidence model {path.name} weighs unknown inputs: {', '.join(unknown)}")
    return result


@cache
def confidence_model(path: Path = DATA_FILE) -> ConfidenceModel:
    """The shipped model (cached)."""
    return read_model(path)


FLAG_BELOW: float = confidence_model().flag_below


def needs_review(confidence: float) -> bool:
    """Whether a start of this confidence is one a person should look at (under :data:`FLAG_BELOW`).

    >>> needs_review(0.0), needs_review(1.0)
    (True, False)
    """
    return confidence < FLAG_BELOW
