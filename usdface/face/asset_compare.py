"""How far two face assets' shapes disagree: every shape at a weight, point by point.

For checking a conversion (an import, a compressed copy, another tool's
export) against its source: the two assets may order, split and join their
points differently, so each point is matched to its closest counterpart by
its rest position and, among the nearest few, by all its shape offsets.

>>> from usdface.face import builtin_face, write_face_asset
>>> import tempfile, pathlib
>>> folder = pathlib.Path(tempfile.mkdtemp())
>>> a = write_face_asset(builtin_face(0), folder / "a.usdc")
>>> shape_mismatch(a, a, {"MBP": "MBP", "AA": "AA"})
0.0
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

import numpy as np
from scipy.spatial import cKDTree

from ..errors import FaceModelError
from ..usd.layers import open_stage
from .evaluator import FaceEvaluator

#: How many nearest rest points are compared in full (coincident points, such as a lip slit's two edges, are among them).
CANDIDATES = 8


def deformation(asset: str | os.PathLike[str], channels: Sequence[str], weight: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(rest points (n, 3), each channel's offsets at ``weight`` side by side (n, 3 * channels)) of every point of a face asset."""
    evaluator = FaceEvaluator.from_stage(open_stage(asset))
    missing = [name for name in channels if name not in evaluator.channels]
    if missing:
        raise FaceModelError(f"{asset} has no channels {', '.join(missing)} (it has {', '.join(evaluator.channels)})")
    weights = np.zeros((len(channels), len(evaluator.channels)))
    for row, name in enumerate(channels):
        weights[row, evaluator.channels.index(name)] = weight
    posed = evaluator.evaluate(weights)
    rest = np.concatenate([mesh.rest_points for mesh in evaluator.meshes]).astype(np.float64)
    moved = np.concatenate([np.asarray(posed[mesh.path], dtype=np.float64) for mesh in evaluator.meshes], axis=1)
    return rest, (moved - rest[None]).transpose(1, 0, 2).reshape(rest.shape[0], -1)


def _farthest(points: tuple[np.ndarray, np.ndarray], others: tuple[np.ndarray, np.ndarray]) -> float:
    """The largest distance from a point of ``points`` (rest and offsets) to its closest point of ``others``."""
    features, other_features = np.hstack(points), np.hstack(others)
    _, candidates = cKDTree(others[0]).query(points[0], k=min(CANDIDATES, others[0].shape[0]))
    candidates = candidates.reshape(points[0].shape[0], -1)
    return float(np.linalg.norm(other_features[candidates] - features[:, None, :], axis=-1).min(axis=1).max())


def shape_mismatch(expected: str | os.PathLike[str], actual: str | os.PathLike[str], channels: Mapping[str, str], weight: float = 1.0) -> float:
    """The worst disagreement, both ways, of ``expected``'s channels (keys) and ``actual``'s (values), as a fraction of the head's size."""
    reference = deformation(expected, list(channels), weight)
    other = deformation(actual, list(channels.values()), weight)
    size = float(np.linalg.norm(np.ptp(reference[0], axis=0)))
    return max(_farthest(reference, other), _farthest(other, reference)) / size
