"""Coarticulation by Cohen–Massaro dominance functions.

Every key spreads a dominance over time (exponential in the distance from its
centre, wider toward the future than the past); a frame's weights are the
keys' intensities blended in proportion to their dominance, so lip rounding
starts before a rounded vowel and tongue-only consonants barely move the
lips. The parameters and their source are in ``data/cohen_massaro.toml``.
Only the ``neighbours`` keys either side of a frame are summed, in chunks of
frames, so time and memory are linear in the shot length.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

import numpy as np

from .timeline import KeyTimeline

CHUNK_FRAMES = 32768


@dataclass(frozen=True)
class DominanceParameters:
    """The model's constants (see ``data/cohen_massaro.toml``)."""

    exponent: float
    floor: float
    neighbours: int
    anticipation_share: float
    anticipation_base: float
    carryover_share: float
    carryover_base: float
    magnitude: dict[str, float]


@lru_cache(maxsize=1)
def default_parameters() -> DominanceParameters:
    """The parameters shipped in ``data/cohen_massaro.toml``."""
    document = tomllib.loads((resources.files(__package__) / "data" / "cohen_massaro.toml").read_text(encoding="utf-8"))
    return DominanceParameters(
        exponent=float(document["exponent"]),
        floor=float(document["floor"]),
        neighbours=int(document["neighbours"]),
        anticipation_share=float(document["anticipation"]["share"]),
        anticipation_base=float(document["anticipation"]["base"]),
        carryover_share=float(document["carryover"]["share"]),
        carryover_base=float(document["carryover"]["base"]),
        magnitude={str(k): float(v) for k, v in document["magnitude"].items()},
    )


def cohen_massaro_weights(timeline: KeyTimeline, n_columns: int, times: np.ndarray) -> np.ndarray:
    """(len(times), n_columns) float64 weights from dominance blending."""
    parameters = default_parameters()
    frames, keys = len(times), len(timeline)
    weights = np.zeros((frames, n_columns))
    if keys == 0 or frames == 0:
        return weights
    duration = timeline.end - timeline.start
    centre = 0.5 * (timeline.start + timeline.end)
    tau_before = parameters.anticipation_share * duration + parameters.anticipation_base
    tau_after = parameters.carryover_share * duration + parameters.carryover_base
    alpha = np.array([parameters.magnitude[r] for r in timeline.representative])
    offsets = np.arange(-parameters.neighbours, parameters.neighbours + 1)
    for first in range(0, frames, CHUNK_FRAMES):
        chunk = times[first : first + CHUNK_FRAMES]
        nearest = np.clip(np.searchsorted(timeline.start, chunk, side="right") - 1, 0, keys - 1)
        candidate = nearest[:, None] + offsets[None, :]
        valid = (candidate >= 0) & (candidate < keys)
        candidate = np.clip(candidate, 0, keys - 1)
        distance = chunk[:, None] - centre[candidate]
        tau = np.where(distance < 0, tau_before[candidate], tau_after[candidate])
        dominance = np.where(valid, alpha[candidate] * np.exp(-((np.abs(distance) / tau) ** parameters.exponent)), 0.0)
        share = dominance / (dominance.sum(axis=1, keepdims=True) + parameters.floor)
        column = timeline.column[candidate]
        usable = valid & (column >= 0)
        cells = (np.arange(len(chunk))[:, None] * n_columns + column)[usable]
        values = (share * timeline.intensity[candidate])[usable]
        summed = np.bincount(cells, weights=values, minlength=len(chunk) * n_columns)
        weights[first : first + len(chunk)] = summed.reshape(len(chunk), n_columns)
    return weights
