"""Registering one surface onto another: similarity from landmarks, optimal-step non-rigid ICP.

- :func:`umeyama` — the least-squares similarity (scale, rotation,
  translation) taking one point set onto another (Umeyama 1991).
- :class:`TriangleSurface` — closest points on a triangle mesh (k-d tree of
  triangle centres, then the exact point–triangle distance of the nearest
  candidates), with barycentric coordinates, normals and whether the point
  lies on an open border.
- :func:`nicp` — Amberg, Romdhani and Vetter's optimal-step non-rigid ICP
  (CVPR 2007): one affine transform per source vertex, a stiffness term
  over the source's edges that is relaxed step by step, closest-point data
  terms (dropped on the target's borders, at large angles and far away)
  and landmark terms. Each step solves the sparse normal equations with
  SuperLU (:func:`scipy.sparse.linalg.splu`).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu
from scipy.spatial import cKDTree

from ..errors import FaceModelError
from .model import vertex_normals
from .topology import border_edges, unique_edges

log = logging.getLogger(__name__)

#: Candidate triangles (nearest centres) examined per closest-point query.
CANDIDATES = 12
#: Query points handled at once (bounds the memory of a closest-point query).
CHUNK = 8192


def umeyama(source: np.ndarray, target: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """(s, R, t) minimising Σ |s R source_i + t − target_i|² (R a proper rotation).

    >>> import numpy as np
    >>> p = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    >>> s, r, t = umeyama(p, 2 * p + 1)
    >>> round(s, 6), np.allclose(r, np.eye(3)), t.round(6).tolist()
    (2.0, True, [1.0, 1.0, 1.0])
    """
    source = np.asarray(source, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    if source.shape != target.shape or source.ndim != 2 or source.shape[1] != 3 or source.shape[0] < 3:
        raise FaceModelError(f"a similarity needs at least 3 matching 3-D points, got {source.shape} and {target.shape}")
    mean_s, mean_t = source.mean(axis=0), target.mean(axis=0)
    a, b = source - mean_s, target - mean_t
    variance = float((a**2).sum()) / source.shape[0]
    if variance <= 0:
        raise FaceModelError("the landmarks all lie at one point")
    u, singular, vt = np.linalg.svd(b.T @ a / source.shape[0])
    sign = np.ones(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        sign[-1] = -1.0
    rotation = u @ np.diag(sign) @ vt
    scale = float((singular * sign).sum()) / variance
    return scale, rotation, mean_t - scale * rotation @ mean_s


def triangle_normals(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Unit normals of the triangles (zero for degenerate ones)."""
    a, b, c = (points[triangles[:, k]] for k in range(3))
    normals = np.cross(b - a, c - a)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return np.divide(normals, length, out=np.zeros_like(normals), where=length > 0)


def closest_on_triangles(query: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Barycentric coordinates (…, 3) of the closest point to ``query`` on triangles (a, b, c), broadcast.

    Ericson, *Real-Time Collision Detection*, 5.1.5, vectorised.
    """
    ab, ac, ap = b - a, c - a, query - a
    d1, d2 = (ab * ap).sum(-1), (ac * ap).sum(-1)
    bp = query - b
    d3, d4 = (ab * bp).sum(-1), (ac * bp).sum(-1)
    cp = query - c
    d5, d6 = (ab * cp).sum(-1), (ac * cp).sum(-1)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    shape = np.broadcast_shapes(d1.shape, d3.shape)
    result = np.empty((*shape, 3))
    # inside the face
    total = va + vb + vc
    total = np.where(np.abs(total) > 1e-30, total, 1e-30)
    v, w = vb / total, vc / total
    result[..., 0], result[..., 1], result[..., 2] = 1 - v - w, v, w

    def put(mask: np.ndarray, u0: np.ndarray, u1: np.ndarray, u2: np.ndarray) -> None:
        result[mask, 0], result[mask, 1], result[mask, 2] = u0[mask], u1[mask], u2[mask]

    zero, one = np.zeros(shape), np.ones(shape)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_bc = np.clip(np.nan_to_num((d4 - d3) / ((d4 - d3) + (d5 - d6))), 0, 1)
        put((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), zero, 1 - t_bc, t_bc)
        t_ac = np.clip(np.nan_to_num(d2 / (d2 - d6)), 0, 1)
        put((vb <= 0) & (d2 >= 0) & (d6 <= 0), 1 - t_ac, zero, t_ac)
        t_ab = np.clip(np.nan_to_num(d1 / (d1 - d3)), 0, 1)
        put((vc <= 0) & (d1 >= 0) & (d3 <= 0), 1 - t_ab, t_ab, zero)
    put((d6 >= 0) & (d5 <= d6), zero, zero, one)
    put((d3 >= 0) & (d4 <= d3), zero, one, zero)
    put((d1 <= 0) & (d2 <= 0), one, zero, zero)
    return result


@dataclass(frozen=True)
class Closest:
    """Closest points: triangle, barycentric coordinates, position, distance, surface normal, on a border."""

    triangle: np.ndarray
    barycentric: np.ndarray
    points: np.ndarray
    distance: np.ndarray
    normals: np.ndarray
    on_border: np.ndarray


class TriangleSurface:
    """A triangle mesh answering closest-point queries."""

    def __init__(self, points: np.ndarray, triangles: np.ndarray):
        self.points = np.asarray(points, dtype=np.float64)
        self.triangles = np.asarray(triangles, dtype=np.int64)
        if self.triangles.ndim != 2 or self.triangles.shape[1] != 3 or self.triangles.size == 0:
            raise FaceModelError("a surface needs (t, 3) triangles")
        corners = self.points[self.triangles]
        self.normals = triangle_normals(self.points, self.triangles)
        self._tree = cKDTree(corners.mean(axis=1))
        border = border_edges(self.triangles)
        self._border_edges = border[:, 0] * self.points.shape[0] + border[:, 1]
        border_vertices = np.zeros(self.points.shape[0], dtype=bool)
        border_vertices[border.reshape(-1)] = True
        self.border_vertices = border_vertices

    def closest(self, query: np.ndarray, query_normals: np.ndarray | None = None, min_cosine: float = 0.0) -> Closest:
        """The closest surface point to each query point; with ``query_normals``, facing triangles are preferred.

        A candidate whose normal makes a cosine below ``min_cosine`` with the
        query's normal is only taken when no candidate faces the query's way.
        """
        query = np.asarray(query, dtype=np.float64)
        chunks = [
            self._closest(query[start : start + CHUNK], None if query_normals is None else query_normals[start : start + CHUNK], min_cosine)
            for start in range(0, query.shape[0], CHUNK)
        ]
        return Closest(*(np.concatenate([getattr(chunk, name) for chunk in chunks]) for name in Closest.__dataclass_fields__))

    def _closest(self, query: np.ndarray, query_normals: np.ndarray | None, min_cosine: float) -> Closest:
        count = min(CANDIDATES, self.triangles.shape[0])
        _, candidates = self._tree.query(query, k=count)
        candidates = candidates.reshape(query.shape[0], count)
        corners = self.points[self.triangles[candidates]]  # (q, k, 3, 3)
        bary = closest_on_triangles(query[:, None, :], corners[:, :, 0], corners[:, :, 1], corners[:, :, 2])
        found = np.einsum("qkc,qkcx->qkx", bary, corners)
        distance = np.linalg.norm(found - query[:, None, :], axis=-1)
        score = distance.copy()
        if query_normals is not None:
            facing = np.einsum("qkx,qx->qk", self.normals[candidates], query_normals)
            score = np.where(facing >= min_cosine, score, score + 1e6)
        best = np.argmin(score, axis=1)
        rows = np.arange(query.shape[0])
        triangle = candidates[rows, best]
        barycentric = bary[rows, best]
        return Closest(triangle, barycentric, found[rows, best], distance[rows, best], self.normals[triangle], self._on_border(triangle, barycentric))

    def _on_border(self, triangle: np.ndarray, barycentric: np.ndarray) -> np.ndarray:
        """Whether each closest point lies on an open edge or border vertex of the surface."""
        corners = self.triangles[triangle]
        zero = barycentric < 1e-6
        border = np.zeros(triangle.size, dtype=bool)
        n = self.points.shape[0]
        for k in range(3):
            a, b = corners[:, (k + 1) % 3], corners[:, (k + 2) % 3]  # the edge opposite corner k
            key = np.minimum(a, b) * n + np.maximum(a, b)
            border |= zero[:, k] & np.isin(key, self._border_edges)
        at_vertex = zero.sum(axis=1) == 2
        vertex = corners[np.arange(triangle.size), np.argmax(~zero, axis=1)]
        return border | (at_vertex & self.border_vertices[vertex])


@dataclass(frozen=True)
class Registration:
    """What :func:`nicp` found: the deformed source points and one 3×4 affine per source vertex."""

    points: np.ndarray
    affines: np.ndarray  # (n, 4, 3): [x y z 1] @ affine = deformed point
    matched: np.ndarray  # which source vertices had a target correspondence in the last step
    residual: np.ndarray  # distance of each matched vertex to its closest target point


#: Weight of the pull toward the starting (identity) transforms.
REGULARITY = 1e-6
#: Default stiffness schedule (head size normalised to 1): from nearly rigid to supple.
STIFFNESS: tuple[float, ...] = (200.0, 100.0, 50.0, 20.0, 10.0, 5.0, 2.0)


def nicp(
    points: np.ndarray,
    triangles: np.ndarray,
    target: TriangleSurface,
    landmark_weights: sp.spmatrix,
    landmark_points: np.ndarray,
    stiffness: Sequence[float] = STIFFNESS,
    landmark_weight: float = 1.0,
    max_distance: float = 0.05,
    min_cosine: float = 0.5,
    iterations: int = 3,
    tolerance: float = 1e-4,
) -> Registration:
    """Optimal-step non-rigid ICP of ``points`` (with ``triangles``) onto ``target`` (see the module docstring).

    Landmark l is the point Σ_i ``landmark_weights[l, i]``·point_i of the
    source (one vertex, or barycentric weights on a triangle) and should
    land on ``landmark_points[l]``.
    Lengths are scaled internally by the source's bounding-box diagonal, so
    ``max_distance`` (the farthest correspondence kept) and ``tolerance``
    are fractions of the head size. The landmark weight falls with the
    stiffness (β = landmark_weight·√(α/α₀)), so the landmarks steer the
    coarse steps and the surface the fine ones.
    """
    points = np.asarray(points, dtype=np.float64)
    n = points.shape[0]
    landmark_points = np.asarray(landmark_points, dtype=np.float64)
    size = float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))
    centre = points.mean(axis=0)
    local = (points - centre) / size
    surface = TriangleSurface((target.points - centre) / size, target.triangles)
    goal_landmarks = (landmark_points - centre) / size

    edges = unique_edges(triangles)
    m = edges.shape[0]
    incidence = sp.csr_matrix(
        (np.r_[np.ones(m), -np.ones(m)], (np.r_[np.arange(m), np.arange(m)], np.r_[edges[:, 0], edges[:, 1]])), shape=(m, n)
    )
    stiff = sp.kron(incidence, sp.identity(4), format="csr")  # γ = 1: translations weigh as much as the linear part
    rows = np.repeat(np.arange(n), 4)
    homogeneous = np.c_[local, np.ones(n)]
    data = sp.csr_matrix((homogeneous.reshape(-1), (rows, np.arange(4 * n))), shape=(n, 4 * n))
    landmark_rows = sp.csr_matrix(landmark_weights) @ data
    stiff_gram = (stiff.T @ stiff).tocsc()
    landmark_gram = (landmark_rows.T @ landmark_rows).tocsc()
    landmark_rhs = landmark_rows.T @ goal_landmarks

    affines = np.tile(np.vstack([np.eye(3), np.zeros((1, 3))]), (n, 1))  # (4n, 3)
    # A faint pull toward the starting transforms keeps pieces without correspondences solvable.
    anchor_gram = REGULARITY * sp.identity(4 * n, format="csc")
    anchor_rhs = REGULARITY * affines
    normals = vertex_normals(local, triangles)
    matched = np.zeros(n, dtype=bool)
    closest = None
    first = float(stiffness[0])
    for alpha in stiffness:
        beta = landmark_weight * np.sqrt(alpha / first)
        for _ in range(iterations):
            deformed = data @ affines
            normals = vertex_normals(deformed, triangles)
            closest = surface.closest(deformed, normals, min_cosine)
            matched = (~closest.on_border) & (closest.distance < max_distance) & (np.einsum("ij,ij->i", closest.normals, normals) >= min_cosine)
            weights = matched.astype(np.float64)
            weighted = sp.diags(weights) @ data
            gram = alpha * alpha * stiff_gram + (weighted.T @ weighted).tocsc() + beta * beta * landmark_gram + anchor_gram
            rhs = weighted.T @ (weights[:, None] * closest.points) + beta * beta * landmark_rhs + anchor_rhs
            solved = splu(gram.tocsc(), permc_spec="COLAMD").solve(rhs)
            change = float(np.abs(solved - affines).max())
            affines = solved
            if change < tolerance:
                break
        log.debug("nicp α=%g: %d of %d matched", alpha, int(matched.sum()), n)
    deformed = data @ affines
    final = surface.closest(deformed, vertex_normals(deformed, triangles), min_cosine)
    matched = (~final.on_border) & (final.distance < max_distance)
    # Back to the caller's units: p' = centre + size * ([local, 1] @ X), with local = (p - centre) / size.
    blocks = affines.reshape(n, 4, 3).copy()
    linear = blocks[:, :3, :]
    translation = blocks[:, 3, :] * size + centre - np.einsum("j,njk->nk", centre, linear)
    result = np.concatenate([linear, translation[:, None, :]], axis=1)
    return Registration(deformed * size + centre, result, matched, final.distance * size)
