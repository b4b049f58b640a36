"""Linear interpolation between consecutive visemes: the thesis's eq. 7.4.

Within key ``k`` (from its start to the next key's start), with
``t* = (t - start_k) / duration_k``, the weights are
``(1 - t*) · intensity_k`` on viseme ``k`` and ``t* · intensity_{k+1}`` on
the next viseme: each marker begins fully on its viseme and blends toward
the next over its duration (SAPI reports the current viseme, its duration and
the next one, and the thesis interpolates exactly so). After the last key the
weights return to rest; before the first they are rest.

The thesis: Tunde Adegbola, *Facial Animation and Speech Synthesis*, MS thesis, DigiPen Institute of Technology, 2008.
"""

from __future__ import annotations

import numpy as np

from .timeline import KeyTimeline


def linear_weights(timeline: KeyTimeline, n_columns: int, times: np.ndarray) -> np.ndarray:
    """(len(times), n_columns) float64 weights by eq. 7.4."""
    frames, keys = len(times), len(timeline)
    if keys == 0 or frames == 0:
        return np.zeros((frames, n_columns))
    index = np.searchsorted(timeline.start, times, side="right") - 1
    started = index >= 0
    current = np.clip(index, 0, keys - 1)
    length = timeline.end[current] - timeline.start[current]
    with np.errstate(divide="ignore", invalid="ignore"):
        progress = np.where(length > 0, (times - timeline.start[current]) / length, 1.0)
    progress = np.clip(progress, 0.0, 1.0)
    following = np.minimum(current + 1, keys - 1)
    has_following = started & (current + 1 < keys)
    rows = np.arange(frames)
    flat = np.concatenate([rows * n_columns + timeline.column[current], rows * n_columns + timeline.column[following]])
    values = np.concatenate(
        [
            np.where(started, (1.0 - progress) * timeline.intensity[current], 0.0),
            np.where(has_following, progress * timeline.intensity[following], 0.0),
        ]
    )
    usable = np.concatenate([timeline.column[current] >= 0, timeline.column[following] >= 0]) & (values > 0)
    summed = np.bincount(flat[usable], weights=values[usable], minlength=frames * n_columns)
    return summed.reshape(frames, n_columns)
