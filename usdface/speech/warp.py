"""Dynamic time warping (DTW) of a recording onto espeak-ng's rendering of its transcript.

The rendering's IPA phone times are exact; each rendered phone's start maps
through the warp path of their cepstra onto the recording. Two things make
the warp hold on a real recording:

- the rendering's pauses, and the near-silence of its voiceless stops'
  closures, become one *template* row each: the mean features of the
  recording's own quietest frames, so silence matches silence whatever the
  room and the noise;
- between any two words (where the rendering runs on) the warp may pass
  through one optional template row, so a pause the speaker makes is a
  pause in the track, and skipping it costs nothing.

Long audio is warped coarse first (frames averaged :data:`COARSE` at a
time, or more, so the coarse matrix stays under :data:`COARSE_CELLS`) and
then at 10 ms in a band of :data:`BAND_FRAMES` around the coarse path, so
time and memory grow linearly with the audio.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..track import SILENCE, PhonemeSegment
from .audio import SAMPLE_RATE, frame_levels_db
from .features import cepstra
from .rendering import CLOSURE_BELOW_DB, Rendering

FPS = 100  # the warp's frames a second
# The coarse warp averages at least this many frames per row and column, more
# when the coarse cost matrix would exceed COARSE_CELLS.
COARSE = 4
COARSE_CELLS = 4_000_000
BAND_FRAMES = 30  # the fine warp's half width around the coarse path (frames)
QUIET_SHARE = 0.1  # the recording's quietest share of frames makes the silence template


def features(samples: np.ndarray) -> np.ndarray:
    """Cepstra (pocketsphinx's front end, 100 frames a second) with their mean removed, and their differences."""
    pcm = np.clip(np.asarray(samples, dtype=np.float64) * 32767.0, -32768, 32767).astype(np.int16)
    values = cepstra(pcm, FPS).astype(np.float64)
    values -= values.mean(axis=0)
    padded = np.pad(values, ((2, 2), (0, 0)), mode="edge")
    deltas = (padded[3:-1] - padded[1:-3] + 2.0 * (padded[4:] - padded[:-4])) / 10.0
    return np.hstack([values, deltas])


@dataclass(frozen=True)
class _Rows:
    """The rendering as warp rows: features, whether a row may be skipped, and which segment each row is (-1: a pause)."""

    features: np.ndarray
    optional: np.ndarray
    owner: np.ndarray


def _rows(rendering: Rendering, rendered: np.ndarray, template: np.ndarray) -> _Rows:
    levels = frame_levels_db(rendering.samples, SAMPLE_RATE, 1.0 / FPS, 0.025)
    levels = np.concatenate([levels, np.full(max(len(rendered) - levels.size, 0), levels[-1] if levels.size else 0.0)])
    quiet = levels[: len(rendered)] < float(np.percentile(levels, 99)) - CLOSURE_BELOW_DB
    rows: list[np.ndarray] = []
    optional: list[bool] = []
    owner: list[int] = []
    segments = rendering.segments
    for index, segment in enumerate(segments):
        if segment.is_silence:
            rows.append(template)
            optional.append(True)
            owner.append(-1)
            continue
        if index and not segments[index - 1].is_silence and segments[index - 1].word_index != segment.word_index:
            rows.append(template)
            optional.append(True)
            owner.append(-1)
        first = min(int(round(segment.start * FPS)), len(rendered) - 1)
        last = max(int(round(segment.end * FPS)), first + 1)
        for frame in range(first, last):
            frame = min(frame, len(rendered) - 1)
            rows.append(template if quiet[frame] else rendered[frame])
            optional.append(False)
            owner.append(index)
    return _Rows(np.array(rows), np.array(optional, dtype=bool), np.array(owner, dtype=np.int64))


def warped_segments(samples: np.ndarray, rendering: Rendering) -> list[PhonemeSegment]:
    """The rendering's segments placed on the recording ``samples`` (16 kHz) by the warp (see the module docstring)."""
    recorded = features(samples)
    rendered = features(rendering.samples)
    quiet = np.argsort(recorded[:, 0])[: max(int(len(recorded) * QUIET_SHARE), 1)]
    rows = _rows(rendering, rendered, recorded[quiet].mean(axis=0))
    path = warp(rows.features, recorded, rows.optional)
    duration = samples.size / SAMPLE_RATE
    pieces: list[tuple[int, int]] = []  # (row owner, first recording frame)
    for row, frame in path:
        owner = int(rows.owner[row]) if not rows.optional[row] else -1 - int(row)
        if not pieces or pieces[-1][0] != owner:
            pieces.append((owner, int(frame)))
    segments: list[PhonemeSegment] = []
    for number, (owner, frame) in enumerate(pieces):
        start = frame / FPS
        end = pieces[number + 1][1] / FPS if number + 1 < len(pieces) else duration
        if end <= start:
            continue
        if owner < 0:
            if segments and segments[-1].is_silence:
                segments[-1] = replace(segments[-1], end=end)
            else:
                segments.append(PhonemeSegment(SILENCE, start, end))
            continue
        segments.append(replace(rendering.segments[owner], start=start, end=end))
    return segments


def _distances(rows: np.ndarray, columns: np.ndarray) -> np.ndarray:
    squared = (rows ** 2).sum(axis=1)[:, None] + (columns ** 2).sum(axis=1)[None, :] - 2.0 * rows @ columns.T
    return np.sqrt(np.maximum(squared, 0.0))


def warp(rows: np.ndarray, columns: np.ndarray, optional: np.ndarray | None = None) -> list[tuple[int, int]]:
    """The warp path ``[(row, column), ...]`` of ``rows`` onto ``columns`` (feature vectors), Euclidean cost.

    Steps go right, down or diagonally (the diagonal costs twice); the path
    runs from the first column to the last, and from the first row to the
    last, except that an ``optional`` row may be skipped (also the first and
    the last). Coarse first, then in a band (see the module docstring).

    >>> a = np.array([[0.0], [1.0], [2.0]]); b = np.array([[0.0], [0.0], [1.0], [2.0]])
    >>> warp(a, b)
    [(0, 0), (0, 1), (1, 2), (2, 3)]
    """
    n, m = len(rows), len(columns)
    optional = np.zeros(n, dtype=bool) if optional is None else np.asarray(optional, dtype=bool)
    factor = max(COARSE, int(math.ceil(math.sqrt(n * m / COARSE_CELLS))))
    if n * m <= 4 * COARSE_CELLS or min(n, m) < 4 * factor:
        low, high = np.zeros(n, dtype=np.int64), np.full(n, m, dtype=np.int64)
    else:
        coarse = _band_warp(_averaged(rows, factor), _averaged(columns, factor), np.zeros(-(-n // factor), dtype=bool),
                            np.zeros(-(-n // factor), dtype=np.int64), np.full(-(-n // factor), -(-m // factor), dtype=np.int64))
        low, high = _band(coarse, factor, n, m, max(BAND_FRAMES, 2 * factor))
    return _band_warp(rows, columns, optional, low, high)


def _averaged(values: np.ndarray, factor: int) -> np.ndarray:
    count = -(-len(values) // factor)
    padded = np.concatenate([values, np.repeat(values[-1:], count * factor - len(values), axis=0)])
    return padded.reshape(count, factor, -1).mean(axis=1)


def _band(coarse: list[tuple[int, int]], factor: int, n: int, m: int, radius: int) -> tuple[np.ndarray, np.ndarray]:
    """For each fine row, the columns within ``radius`` of the coarse path (monotone, covering both ends)."""
    low = np.full(n, m, dtype=np.int64)
    high = np.zeros(n, dtype=np.int64)
    for row, column in coarse:
        first, last = row * factor, min((row + 1) * factor, n)
        low[first:last] = np.minimum(low[first:last], column * factor)
        high[first:last] = np.maximum(high[first:last], min((column + 1) * factor, m))
    low = np.maximum(np.minimum.accumulate(low[::-1])[::-1] - radius, 0)
    high = np.minimum(np.maximum.accumulate(high) + radius, m)
    low[0], high[-1] = 0, m
    return low, high


def _band_warp(rows: np.ndarray, columns: np.ndarray, optional: np.ndarray, low: np.ndarray, high: np.ndarray) -> list[tuple[int, int]]:
    """DTW within columns ``low[i]`` to ``high[i]`` of each row ``i`` (see :func:`warp`).

    Each row is one vectorised scan: with ``A[j]`` the best of the row above
    at ``j`` and diagonally before, ``D[j] = c[j] + min(A[j], D[j - 1])`` is
    the cumulative cost plus a running minimum.
    """
    n = len(rows)
    width = int((high - low).max())
    table = np.full((n, width), np.inf)
    starts = np.zeros(n, dtype=bool)
    starts[0] = True
    if n > 1 and optional[0]:
        starts[1] = True

    def previous(row: int, first: int, last: int) -> np.ndarray:
        """The table's row ``row`` at columns ``first`` to ``last`` (inf outside its band)."""
        values = np.full(last - first, np.inf)
        lo, hi = max(first, int(low[row])), min(last, int(high[row]))
        if hi > lo:
            values[lo - first: hi - first] = table[row, lo - low[row]: hi - low[row]]
        return values

    for i in range(n):
        first, last = int(low[i]), int(high[i])
        cost = _distances(rows[i:i + 1], columns[first:last])[0]
        above = [i - 1] if i else []
        if i >= 2 and optional[i - 1]:
            above.append(i - 2)
        total = np.cumsum(cost)
        if above:
            vertical = np.minimum.reduce([previous(r, first, last) for r in above])
            diagonal = np.minimum.reduce([previous(r, first - 1, last - 1) for r in above]) if first else None
            best = vertical.copy()
            if diagonal is not None:
                best = np.minimum(best, diagonal + cost)
            else:
                best[1:] = np.minimum(best[1:], vertical[:-1] + cost[1:])
            if starts[i] and first == 0:
                best[0] = min(best[0], 0.0)
            shifted = np.concatenate(([0.0], total[:-1]))
            table[i, : last - first] = total + np.minimum.accumulate(best - shifted)
        elif first == 0:
            table[i, : last - first] = total
    return _walk_back(rows, columns, optional, low, high, table, starts)


def _walk_back(rows: np.ndarray, columns: np.ndarray, optional: np.ndarray, low: np.ndarray, high: np.ndarray,
               table: np.ndarray, starts: np.ndarray) -> list[tuple[int, int]]:
    n, m = len(rows), len(columns)

    def value(row: int, column: int) -> float:
        if column < low[row] or column >= high[row]:
            return math.inf
        return float(table[row, column - low[row]])

    ends = [n - 1] + ([n - 2] if n >= 2 and optional[n - 1] else [])
    i, j = min(ends, key=lambda row: value(row, m - 1)), m - 1
    path = [(i, j)]
    while not (j == 0 and starts[i]):
        cost = float(_distances(rows[i:i + 1], columns[j:j + 1])[0, 0])
        above = ([i - 1] if i else []) + ([i - 2] if i >= 2 and optional[i - 1] else [])
        options = [(value(i, j - 1), i, j - 1)] if j else []
        for row in above:
            options.append((value(row, j), row, j))
            if j:
                options.append((value(row, j - 1) + cost, row, j - 1))
        best = min(options)
        if not math.isfinite(best[0]):
            break
        _, i, j = best
        path.append((i, j))
    return path[::-1]

