"""Driving a face's blend-shape channels from viseme weights.

:func:`drive_matrix` builds the (visemes × channels) matrix that turns
viseme weights into channel weights, choosing the first that fits:

1. the face has a channel for every viseme of the set: drive them directly;
2. the face has a channel for every fd16 viseme: drive each viseme's
   ``representative_fd16`` shape;
3. the face has a channel for every viseme of another registered set (a
   head that brings Oculus's ``viseme_*`` shapes, say): drive the viseme of
   that set that :func:`~usdface.visemes.sets.convert` gives;
4. ``recipes`` (fd16 viseme → {channel: weight}, e.g. ARKit shapes) are
   given: drive each viseme's representative's recipe.

The rest viseme drives nothing (a zero row). Names are compared after
``normalise`` (for example ``str.lower``, or stripping a ``viseme_`` prefix).

>>> channels = [v for v in sets.viseme_set("fd16").visemes if v != "sil"]
>>> matrix = drive_matrix("madsen4", channels)
>>> channels[int(matrix[sets.viseme_set("madsen4").visemes.index("closed")].argmax())]
'MBP'
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping, Sequence

import numpy as np

from ..errors import VisemeSetError
from . import sets

log = logging.getLogger(__name__)


def drive_matrix(
    viseme_set: str | sets.VisemeSet,
    channels: Sequence[str],
    recipes: Mapping[str, Mapping[str, float]] | None = None,
    normalise: Callable[[str], str] = lambda n: n,
) -> np.ndarray:
    """A float32 (len(visemes), len(channels)) matrix from viseme to channel weights."""
    chosen = sets.viseme_set(viseme_set)
    index = {normalise(c): i for i, c in reversed(list(enumerate(channels)))}
    speaking = [v for v in chosen.visemes if v != chosen.rest]
    matrix = np.zeros((len(chosen.visemes), len(channels)), dtype=np.float32)
    fd16 = sets.viseme_set("fd16")
    fd16_speaking = [v for v in fd16.visemes if v != fd16.rest]
    if all(normalise(v) in index for v in speaking):
        for row, viseme in enumerate(chosen.visemes):
            if viseme != chosen.rest:
                matrix[row, index[normalise(viseme)]] = 1.0
        return matrix
    if all(normalise(v) in index for v in fd16_speaking):
        for row, viseme in enumerate(chosen.visemes):
            if viseme != chosen.rest:
                matrix[row, index[normalise(chosen.representative_fd16[viseme])]] = 1.0
        return matrix
    own = _complete_set(index, normalise)
    if own is not None:
        for row, viseme in enumerate(chosen.visemes):
            if viseme != chosen.rest:
                matrix[row, index[normalise(sets.convert(viseme, chosen, own))]] = 1.0
        return matrix
    if recipes is None:
        missing = [v for v in fd16_speaking if normalise(v) not in index]
        raise VisemeSetError(
            f"the face's channels name neither the {chosen.name} visemes nor all fd16 visemes "
            f"(missing {' '.join(missing)}), and no recipes were given"
        )
    absent: set[str] = set()
    for row, viseme in enumerate(chosen.visemes):
        if viseme == chosen.rest:
            continue
        representative = chosen.representative_fd16[viseme]
        if representative not in recipes:
            raise VisemeSetError(f"the recipes have no entry for fd16 viseme {representative!r} (needed by {chosen.name} {viseme!r})")
        for channel, weight in recipes[representative].items():
            if normalise(channel) in index:
                matrix[row, index[normalise(channel)]] = float(weight)
            else:
                absent.add(channel)
    if absent:
        log.warning("recipe channels the face lacks (ignored): %s", ", ".join(sorted(absent)))
    return matrix


def _complete_set(index: Mapping[str, int], normalise: Callable[[str], str]) -> sets.VisemeSet | None:
    """The registered set with the most visemes whose every speaking viseme is a channel, or None."""
    complete = []
    for name in sets.viseme_sets():
        candidate = sets.viseme_set(name)
        if all(normalise(v) in index for v in candidate.visemes if v != candidate.rest):
            complete.append(candidate)
    return max(complete, key=lambda item: len(item.visemes)) if complete else None


def drive_weights(viseme_weights: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """Channel weights (frames, channels) = viseme weights @ matrix, clamped to [0, 1]."""
    weights = np.asarray(viseme_weights, dtype=np.float32)
    if weights.ndim != 2 or weights.shape[1] != matrix.shape[0]:
        raise VisemeSetError(f"viseme weights of shape {weights.shape} do not fit a drive matrix of shape {matrix.shape}")
    return np.clip(weights @ matrix, 0.0, 1.0)
