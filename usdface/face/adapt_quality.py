"""Measuring an adaptation against the same-topology result (eq. 7.3) on a remeshed head.

:func:`remesh_skin` decimates a face model's skin into a head of another
topology (quadric decimation, fast-simplification). :func:`compare` adapts
nothing itself: given the adapted model and the same-topology specific
model the head was made from, it resamples the specific model's offsets
onto the remeshed surface by closest point (triangle and barycentric
coordinates, facing triangles preferred) and reports the distance to the
adapted offsets, per shape, over the lips and the whole moving face.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .adapt import skin_mesh
from .mesh_io import HeadMesh
from .model import FaceModel, vertex_normals
from .registration import TriangleSurface, umeyama

#: Lips region: remeshed vertices within this distance (cm) of the mouth landmarks.
LIPS_RADIUS = 1.0
#: Whole face: remeshed vertices that some compared shape moves by more than this (cm).
MOVING = 0.01


def remesh_skin(model: FaceModel, parts: Sequence[str] = ("Skin",), keep: float = 0.25) -> HeadMesh:
    """``parts`` of ``model`` as one head decimated to ``keep`` of their triangles (in the model's frame)."""
    import fast_simplification

    vertices, triangles = skin_mesh(model, [model.part(part) for part in parts])
    points = model.points[vertices]
    decimated, faces = fast_simplification.simplify(points.astype(np.float32), triangles.astype(np.int32), target_reduction=1.0 - keep)
    decimated = np.asarray(decimated, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    return HeadMesh(decimated, np.full(faces.shape[0], 3, dtype=np.int64), faces.reshape(-1), name=f"{model.name}_remesh")


@dataclass(frozen=True)
class ShapeError:
    """Offset error (mm) of one shape: RMS and 95th percentile over the lips and the whole face."""

    lips_rms: float
    lips_p95: float
    face_rms: float
    face_p95: float


def _dense(model: FaceModel, weights: Mapping[str, float]) -> np.ndarray:
    dense = np.zeros((model.vertex_count, 3))
    for name, weight in weights.items():
        target = model.target(name)
        dense[target.indices] += weight * target.offsets
    return dense


def compare(
    adapted: FaceModel,
    specific: FaceModel,
    head_points: np.ndarray,
    head: HeadMesh,
    shapes: Mapping[str, Mapping[str, float]],
    mouth: np.ndarray,
    parts: Sequence[str] = ("Skin",),
) -> dict[str, ShapeError]:
    """Per shape ({name: channel weights}), the error of the adapted offsets on the head's vertices.

    ``head_points`` are the head's points in ``specific``'s frame (the
    adapted model is in its source's frame: the two are aligned first);
    ``mouth`` holds the mouth landmark positions (``specific``'s frame)
    that define the lips region. The last entry, ``"all"``, pools every shape.
    """
    count = head_points.shape[0]
    scale, rotation, _ = umeyama(adapted.points[:count], head_points)
    vertices, triangles = skin_mesh(specific, [specific.part(part) for part in parts])
    points = specific.points[vertices]
    head_triangles = head.face_vertex_indices.reshape(-1, 3)
    closest = TriangleSurface(points, triangles).closest(head_points, vertex_normals(head_points, head_triangles), 0.5)
    lips = cKDTree(mouth).query(head_points)[0] < LIPS_RADIUS
    expected, found = {}, {}
    for name, weights in shapes.items():
        dense = _dense(specific, weights)[vertices]
        expected[name] = np.einsum("qc,qcx->qx", closest.barycentric, dense[triangles[closest.triangle]])
        found[name] = scale * _dense(adapted, weights)[:count] @ rotation.T
    moving = np.zeros(count, dtype=bool)
    for name in shapes:
        moving |= np.linalg.norm(expected[name], axis=1) > MOVING
    errors = {name: 10.0 * np.linalg.norm(expected[name] - found[name], axis=1) for name in shapes}
    result = {name: _summary(error, lips, moving) for name, error in errors.items()}
    pooled = np.stack(list(errors.values()))
    result["all"] = _summary(pooled, np.broadcast_to(lips, pooled.shape), np.broadcast_to(moving, pooled.shape))
    return result


def _summary(error: np.ndarray, lips: np.ndarray, face: np.ndarray) -> ShapeError:
    def rms(values: np.ndarray) -> float:
        return float(np.sqrt(np.mean(values**2)))

    return ShapeError(rms(error[lips]), float(np.percentile(error[lips], 95)), rms(error[face]), float(np.percentile(error[face], 95)))
