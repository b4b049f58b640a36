"""Keys to interpolate: the kept markers as contiguous time spans in numpy arrays.

:func:`build_timeline` skips dropped markers, checks the rest (overlaps,
unknown visemes) and closes the gaps between consecutive kept markers at
their midpoint, so the time of a dropped marker (or of an uncovered gap) goes
half to the marker before it and half to the one after.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import EditError, VisemeSetError
from ..visemes.markers import VisemeMarker
from ..visemes.sets import VisemeSet

OVERLAP_TOLERANCE = 1e-6


@dataclass(frozen=True, eq=False)
class KeyTimeline:
    """Kept markers in time order; key ``k`` spans ``[start[k], end[k])`` and ``end[k] == start[k + 1]``."""

    names: tuple[str, ...]
    start: np.ndarray
    end: np.ndarray
    column: np.ndarray
    intensity: np.ndarray
    closed: np.ndarray
    representative: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.names)

    def select(self, keep: np.ndarray) -> KeyTimeline:
        """The keys where the boolean mask ``keep`` is true (spans unchanged)."""
        indices = np.flatnonzero(keep)
        return KeyTimeline(
            tuple(self.names[i] for i in indices),
            self.start[indices],
            self.end[indices],
            self.column[indices],
            self.intensity[indices],
            self.closed[indices],
            tuple(self.representative[i] for i in indices),
        )


def build_timeline(markers: Sequence[VisemeMarker], columns: Sequence[str], viseme_set: VisemeSet) -> KeyTimeline:
    """The keys of the kept ``markers``, with their column index in ``columns`` (-1: rest without a column)."""
    column_of = {name: index for index, name in enumerate(columns)}
    if viseme_set.rest not in column_of:
        column_of[viseme_set.rest] = -1
    kept = sorted((m for m in markers if m.reduction != "dropped"), key=lambda m: m.start)
    visemes = [m.viseme for m in kept]
    for marker in (kept[i] for i, v in enumerate(visemes) if v not in column_of):
        if marker.viseme not in viseme_set.visemes:
            raise VisemeSetError(f"marker {marker.name}: unknown viseme {marker.viseme!r} for set {viseme_set.name} ({' '.join(viseme_set.visemes)})")
        raise VisemeSetError(f"marker {marker.name}: viseme {marker.viseme} has no weight column among {' '.join(columns)}")
    start = np.array([m.start for m in kept], dtype=np.float64)
    end = start + np.array([m.duration for m in kept], dtype=np.float64)
    overlapping = np.flatnonzero(start[1:] < end[:-1] - OVERLAP_TOLERANCE)
    if len(overlapping):
        previous, marker = kept[overlapping[0]], kept[overlapping[0] + 1]
        raise EditError(
            f"markers {previous.name} ({previous.start:.3f}-{previous.end:.3f} s) and "
            f"{marker.name} ({marker.start:.3f}-{marker.end:.3f} s) overlap"
        )
    if len(kept) > 1:
        boundary = np.where(end[:-1] < start[1:], 0.5 * (end[:-1] + start[1:]), start[1:])
        end[:-1] = boundary
        start[1:] = boundary
    return KeyTimeline(
        names=tuple(m.name for m in kept),
        start=start,
        end=end,
        column=np.array([column_of[v] for v in visemes], dtype=np.int64),
        intensity=np.array([m.intensity for m in kept], dtype=np.float64),
        closed=np.array([v == viseme_set.closed for v in visemes], dtype=bool),
        representative=tuple(viseme_set.representative_fd16[v] for v in visemes),
    )
