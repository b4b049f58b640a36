"""Viseme markers → per-frame viseme weights, by a registry of interpolators.

:func:`viseme_weights` samples frame ``f`` at time ``f / fps``. Dropped
markers are skipped (their time goes to their neighbours); each marker's
``intensity`` and the per-frame ``articulation`` (0..1, e.g. from the audio
level) scale the weights. Whatever the method, the passes of
:mod:`usdface.interpolation.guarantees` then hold: no key shorter than a
frame, one frame of full closure for every M/B/P marker, no single-frame
flicker, weights in [0, 1].

>>> from usdface.visemes import VisemeMarker
>>> markers = [VisemeMarker("w000_p00", "MBP", 0.0, 0.1), VisemeMarker("w000_p01", "AA", 0.1, 0.2)]
>>> weights = viseme_weights(markers, ["MBP", "AA"], fps=10, n_frames=4)
>>> weights.round(2).tolist()
[[1.0, 0.0], [0.0, 1.0], [0.0, 0.5], [0.0, 0.0]]
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from ..errors import VisemeSetError
from ..visemes import sets
from ..visemes.markers import VisemeMarker
from . import guarantees
from .cohen_massaro import cohen_massaro_weights
from .linear import linear_weights
from .timeline import KeyTimeline, build_timeline

Interpolator = Callable[[KeyTimeline, int, np.ndarray], np.ndarray]

_interpolators: dict[str, Interpolator] = {
    "linear": linear_weights,
    "cohen_massaro": cohen_massaro_weights,
}


def interpolators() -> tuple[str, ...]:
    """The registered interpolation methods."""
    return tuple(_interpolators)


def register_interpolator(name: str, function: Interpolator) -> None:
    """Add a method: ``function(timeline, n_columns, times) -> (frames, n_columns)`` weights."""
    _interpolators[name] = function


def viseme_weights(
    markers: Sequence[VisemeMarker],
    visemes: Sequence[str],
    fps: float,
    n_frames: int,
    method: str = "linear",
    articulation: np.ndarray | None = None,
    viseme_set: str | sets.VisemeSet | None = None,
) -> np.ndarray:
    """(n_frames, len(visemes)) float32 weights of the markers' visemes.

    ``viseme_set`` says which set the markers use (for its rest and closed
    visemes); by default it is the first registered set holding every column
    and marker viseme.
    """
    if method not in _interpolators:
        raise VisemeSetError(f"unknown interpolation method {method!r}: expected one of {', '.join(_interpolators)}")
    if not fps > 0 or n_frames < 0:
        raise VisemeSetError(f"need fps > 0 and n_frames >= 0 (got fps={fps}, n_frames={n_frames})")
    columns = list(visemes)
    if len(set(columns)) != len(columns):
        raise VisemeSetError(f"duplicate viseme columns: {' '.join(columns)}")
    chosen = sets.viseme_set(viseme_set) if viseme_set is not None else _infer_set(columns, markers)
    for column in columns:
        chosen.check(column)
    timeline = guarantees.widen_short_keys(build_timeline(markers, columns, chosen), 1.0 / fps)
    times = np.arange(n_frames, dtype=np.float64) / fps
    weights = _interpolators[method](timeline, len(columns), times)
    if articulation is not None:
        level = np.asarray(articulation, dtype=np.float64)
        if level.shape != (n_frames,):
            raise VisemeSetError(f"articulation must hold one value per frame ({n_frames}), not shape {level.shape}")
        weights *= np.clip(level, 0.0, 1.0)[:, None]
    closures = guarantees.enforce_closures(weights, timeline, fps)
    guarantees.suppress_flicker(weights, keep=closures)
    return guarantees.clamp(weights).astype(np.float32)


def _infer_set(columns: Sequence[str], markers: Sequence[VisemeMarker]) -> sets.VisemeSet:
    needed = set(columns) | {m.viseme for m in markers}
    for name in sets.viseme_sets():
        candidate = sets.viseme_set(name)
        if needed <= set(candidate.visemes):
            return candidate
    raise VisemeSetError(f"no registered viseme set holds all of {' '.join(sorted(needed))}: pass viseme_set")


__all__ = ["KeyTimeline", "interpolators", "register_interpolator", "viseme_weights"]
