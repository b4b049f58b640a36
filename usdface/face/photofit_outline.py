"""Outlines for PhotoFit: the subject's in a photograph (sub-pixel, per row) and the projected head's.

The subject is the pixels unlike the background (read from the image
border), its edges placed to a fraction of a pixel by the edge pixels'
coverage (:class:`Outline`). The head's outline is, per row, the projected
skin edge furthest left or right that crosses it (:func:`outline_crossings`).
:func:`front_outline_problem` and :func:`profile_outline_problem` say when a
photograph's outline cannot be trusted (hair or a busy background joins it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .detect import smoothed
from .photofit_landmarks import MULTI_PIE

#: A pixel belongs to the subject when a channel differs from the background by more than this (8-bit).
FOREGROUND_THRESHOLD = 12
#: The subject covers at least this share of a photograph whose outline is used.
MIN_SUBJECT = 0.02
#: The subject's own contrast against the background is read this many pixels inside its outline.
EDGE_INSET = 3
#: A front outline is trusted when, at the eyes, the subject is this many times as wide as the outer eye corners are
#: apart (a head is about 1.7 times; hair adds some) and stays inside the image; else hair or a busy background joins it.
OUTLINE_WIDTH_RANGE = (1.2, 3.0)


def _difference(image: np.ndarray) -> np.ndarray:
    """Per pixel, the largest channel difference from the background (the median of the image's border)."""
    pixels = image.astype(np.float32)
    border = np.concatenate([pixels[0], pixels[-1], pixels[:, 0], pixels[:, -1]])
    return np.abs(pixels - np.median(border, axis=0)).max(axis=2)


def foreground(image: np.ndarray) -> np.ndarray:
    """The subject's mask: pixels unlike the background (the median of the image's border), largest blob, holes filled."""
    from scipy import ndimage

    difference = _difference(smoothed(image))
    mask = difference > FOREGROUND_THRESHOLD
    labels, found = ndimage.label(mask)
    if found == 0:
        return mask
    sizes = ndimage.sum(mask, labels, index=np.arange(1, found + 1))
    return ndimage.binary_fill_holes(labels == 1 + int(np.argmax(sizes)))


def stands_out(image: np.ndarray) -> bool:
    """Whether a subject covering at least :data:`MIN_SUBJECT` of the image stands out from its background."""
    return bool(foreground(image).sum() >= MIN_SUBJECT * image.shape[0] * image.shape[1])


@dataclass(frozen=True)
class Outline:
    """Per image row, where the subject starts and ends (continuous x, sub-pixel; NaN on empty rows)."""

    left: np.ndarray
    right: np.ndarray

    @classmethod
    def of(cls, image: np.ndarray) -> Outline:
        """The outline of the image's subject (:func:`foreground`), its edges placed by the edge pixels' coverage."""
        mask = foreground(image)
        difference = _difference(image)
        rows = mask.any(axis=1)
        width = mask.shape[1]
        first = np.argmax(mask, axis=1)
        last = width - 1 - np.argmax(mask[:, ::-1], axis=1)
        index = np.arange(mask.shape[0])

        def coverage(edge: np.ndarray, inward: int) -> np.ndarray:
            # The edge pixel mixes subject and background: its share of the subject's contrast, read a few pixels in.
            inside = np.clip(edge + inward * EDGE_INSET, 0, width - 1)
            contrast = np.maximum(difference[index, inside], 1.0)
            outside = np.clip(edge - inward, 0, width - 1)
            share = np.clip((difference[index, edge] + difference[index, outside]) / contrast, 0.0, 2.0)
            return share

        left = np.where(rows, first + 1.0 - coverage(first, 1), np.nan)
        right = np.where(rows, last + coverage(last, -1), np.nan)
        return cls(left.astype(np.float64), right.astype(np.float64))

    def at(self, side: str, y: np.ndarray) -> np.ndarray:
        """The outline's x on ``side`` ("left" or "right") at continuous rows ``y`` (linear between row centres)."""
        values = self.left if side == "left" else self.right
        index = np.clip(np.asarray(y) - 0.5, 0.0, values.size - 1.0)
        low = np.floor(index).astype(np.int64)
        high = np.minimum(low + 1, values.size - 1)
        weight = index - low
        return (1.0 - weight) * values[low] + weight * values[high]

    @property
    def rows(self) -> tuple[int, int]:
        """The first row the subject is on and the one after its last."""
        filled = np.flatnonzero(np.isfinite(self.left))
        return int(filled[0]), int(filled[-1]) + 1


def front_outline_problem(image: np.ndarray, outline: Outline, pixels: np.ndarray) -> str | None:
    """Why the front photograph's outline cannot be trusted (None when it can): see :data:`OUTLINE_WIDTH_RANGE`.

    ``pixels``: the detected 68 landmarks (iBUG numbering).
    """
    height, width = image.shape[:2]
    if not stands_out(image):
        return "the subject does not stand out from the background"
    corners = pixels[[MULTI_PIE["eyeOuterCornerRight"], MULTI_PIE["eyeOuterCornerLeft"]]]
    row = int(np.clip(np.round(corners[:, 1].mean()), 0, height - 1))
    left, right = outline.left[row], outline.right[row]
    if not (np.isfinite(left) and np.isfinite(right)):
        return "nothing stands out from the background at the eyes"
    if left <= 1.0 or right >= width - 1.0:
        return "at the eyes the subject runs off the image (hair or a busy background joins it)"
    ratio = (right - left) / max(float(np.linalg.norm(corners[1] - corners[0])), 1.0)
    low, high = OUTLINE_WIDTH_RANGE
    if not low <= ratio <= high:
        return f"at the eyes the subject is {ratio:.1f} times as wide as the eyes are apart (a head: {low}-{high}); hair or the background joins it"
    return None


def profile_outline_problem(outline: Outline, width: int) -> str | None:
    """Why a profile's outline cannot be trusted: it touches the image's sides over its middle rows (None when it does not)."""
    top, bottom = outline.rows
    middle = np.arange(top + (bottom - top) // 3, bottom - (bottom - top) // 3)
    left, right = outline.left[middle], outline.right[middle]
    if not np.isfinite(left).any() or (np.nanmin(left) <= 1.0 or np.nanmax(right) >= width - 1.0):
        return "runs off the image (hair or a busy background joins it)"
    return None


def outline_crossings(projected: np.ndarray, edges: np.ndarray, side: str, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the projected mesh's outline crosses each of ``rows``: the edge furthest to ``side`` that crosses it.

    Returns (rows kept, (k, 2) edges, (k,) weights w), the crossing being
    (1 − w)·a + w·b of the edge's projected ends.
    """
    ya = projected[edges[:, 0], 1]
    yb = projected[edges[:, 1], 1]
    low = np.minimum(ya, yb)
    high = np.maximum(ya, yb)
    kept, chosen, weights = [], [], []
    for row in rows:
        crossing = np.flatnonzero((low <= row) & (high > row))
        if crossing.size == 0:
            continue
        w = (row - ya[crossing]) / (yb[crossing] - ya[crossing])
        x = (1.0 - w) * projected[edges[crossing, 0], 0] + w * projected[edges[crossing, 1], 0]
        best = int(np.argmax(x) if side == "right" else np.argmin(x))
        kept.append(row)
        chosen.append(edges[crossing[best]])
        weights.append(w[best])
    if not kept:
        return np.zeros(0), np.zeros((0, 2), dtype=np.int64), np.zeros(0)
    return np.asarray(kept), np.asarray(chosen, dtype=np.int64), np.asarray(weights)
