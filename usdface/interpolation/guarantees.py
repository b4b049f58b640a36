"""The guarantees every interpolator's output gets, as separate passes.

1. **No sub-frame keys** (:func:`widen_short_keys`, before sampling): every
   kept marker lasts at least one frame, widened into the spare time of its
   neighbours (time beyond a neighbour's own frame). A marker that cannot get
   a frame is folded into its neighbours (its time split between them) —
   except a closure (M/B/P), which pass 2 takes care of.
2. **Closure** (:func:`enforce_closures`, after sampling): every
   closed-viseme marker gets one frame of full closure: the frame inside the
   marker where the closed weight is highest (or the nearest frame when the
   marker falls between frames) is set to the marker's intensity (at most 1)
   with every other weight 0, whatever the articulation.
3. **No flicker** (:func:`suppress_flicker`): no weight channel is active
   (above ``threshold``) on a single isolated frame, closures excepted.
4. **Range** (:func:`clamp`): weights in [0, 1].
"""

from __future__ import annotations

import heapq
import logging
import math

import numpy as np

from .timeline import KeyTimeline

log = logging.getLogger(__name__)

FLICKER_THRESHOLD = 0.01


def widen_short_keys(timeline: KeyTimeline, min_duration: float) -> KeyTimeline:
    """``timeline`` with every key at least ``min_duration`` long (see the module notes).

    The shortest key is taken first (the earliest of equal ones), again
    after each change, from a heap of the keys' lengths.
    """
    start, end = timeline.start.tolist(), timeline.end.tolist()
    keys = len(start)
    alive = [True] * keys
    stuck = [False] * keys
    tolerance = 1e-9 * max(1.0, min_duration)
    heap = [(end[k] - start[k], k) for k in range(keys) if end[k] - start[k] < min_duration - tolerance]
    heapq.heapify(heap)
    while heap:
        length, key = heapq.heappop(heap)
        if not alive[key] or stuck[key] or end[key] - start[key] != length:
            continue  # stale: the key was folded, stuck, or changed and queued again
        before = _neighbour(alive, key, -1)
        after = _neighbour(alive, key, +1)
        spare_before = start[key] if before < 0 else end[before] - start[before] - min_duration
        spare_after = math.inf if after < 0 else end[after] - start[after] - min_duration
        spare_before, spare_after = max(spare_before, 0.0), max(spare_after, 0.0)
        deficit = min_duration - length
        if spare_before + spare_after >= deficit - tolerance:
            take_before = min(spare_before, max(deficit / 2, deficit - spare_after))
            take_after = deficit - take_before
            start[key] -= take_before
            end[key] += take_after
            if before >= 0:
                end[before] = start[key]
            if after >= 0:
                start[after] = end[key]
            changed: tuple[int, ...] = (key, before, after)
        elif timeline.closed[key]:
            stuck[key] = True  # enforce_closures gives it its frame
            continue
        else:
            middle = 0.5 * (start[key] + end[key])
            if before >= 0:
                end[before] = middle
            if after >= 0:
                start[after] = middle
            alive[key] = False
            changed = (before, after)
            log.debug("marker %s is shorter than a frame with no room to widen: folded into its neighbours", timeline.names[key])
        for other in changed:
            if other >= 0 and alive[other] and not stuck[other] and end[other] - start[other] < min_duration - tolerance:
                heapq.heappush(heap, (end[other] - start[other], other))
    widened = KeyTimeline(
        timeline.names, np.array(start, dtype=np.float64), np.array(end, dtype=np.float64),
        timeline.column, timeline.intensity, timeline.closed, timeline.representative,
    )
    return widened if all(alive) else widened.select(np.array(alive, dtype=bool))


def _neighbour(alive: list[bool], key: int, step: int) -> int:
    index = key + step
    while 0 <= index < len(alive) and not alive[index]:
        index += step
    return index if 0 <= index < len(alive) else -1


def suppress_flicker(weights: np.ndarray, keep: np.ndarray | None = None, threshold: float = FLICKER_THRESHOLD) -> np.ndarray:
    """Zero every weight above ``threshold`` on one frame but not on the frames either side (in place).

    Cells where the boolean mask ``keep`` is true (the closures) are left alone.
    """
    if len(weights) == 0:
        return weights
    active = weights > threshold
    neighbours = np.zeros_like(active)
    neighbours[1:] |= active[:-1]
    neighbours[:-1] |= active[1:]
    isolated = active & ~neighbours
    if keep is not None:
        isolated &= ~keep
    weights[isolated] = 0.0
    return weights


def enforce_closures(weights: np.ndarray, timeline: KeyTimeline, fps: float) -> np.ndarray:
    """Give every closed-viseme key one frame of full closure (in place; see the module notes).

    Returns the boolean mask of the closure cells it set.
    """
    frames = len(weights)
    closures = np.zeros(weights.shape, dtype=bool)
    closure_levels: dict[int, float] = {}
    keys = np.flatnonzero(timeline.closed & (timeline.column >= 0))
    # Python floats and ints from here: a key costs a few microseconds, not a dozen numpy scalar calls.
    starts, ends = timeline.start[keys].tolist(), timeline.end[keys].tolist()
    columns, intensities = timeline.column[keys].tolist(), timeline.intensity[keys].tolist()
    for start, end, column, intensity in zip(starts, ends, columns, intensities):
        if frames == 0 or end * fps < -0.5 or start * fps > frames - 0.5:
            continue
        first, last = max(math.ceil(start * fps), 0), min(math.ceil(end * fps) - 1, frames - 1)
        if first <= last:
            frame = first + int(np.argmax(weights[first : last + 1, column]))
        else:
            frame = min(max(round(0.5 * (start + end) * fps), 0), frames - 1)
        level = max(min(intensity, 1.0), closure_levels.get(frame, 0.0))
        closure_levels[frame] = level
        weights[frame] = 0.0
        weights[frame, column] = level
        closures[frame, column] = True
    return closures


def clamp(weights: np.ndarray) -> np.ndarray:
    """Weights clipped to [0, 1] (in place)."""
    return np.clip(weights, 0.0, 1.0, out=weights)
