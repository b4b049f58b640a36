"""Mesh topology over numpy arrays: polygons to triangles, the triangles of some faces, edges and borders.

A polygon mesh is given as USD gives it: ``counts`` (one vertex count per
face) and ``indices`` (the faces' vertex indices, concatenated). Triangles
are (t, 3) vertex indices; edges are (e, 2) vertex pairs, the smaller first,
in ``np.unique`` order.
"""

from __future__ import annotations

import numpy as np


def triangulate(counts: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """Fan-triangulate polygons: (t, 3) vertex indices, for consumers that need triangles.

    >>> triangulate(np.array([4, 3]), np.array([0, 1, 2, 3, 2, 1, 4])).tolist()
    [[0, 1, 2], [0, 2, 3], [2, 1, 4]]
    """
    counts = np.asarray(counts, dtype=np.int64)
    indices = np.asarray(indices, dtype=np.int64)
    starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
    per_face = counts - 2
    face = np.repeat(np.arange(counts.size), per_face)
    step = np.arange(face.size) - np.repeat(np.cumsum(per_face) - per_face, per_face)
    first = starts[face]
    return np.stack([indices[first], indices[first + step + 1], indices[first + step + 2]], axis=1)


def face_mask(counts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Per face, whether it is one of ``faces`` (face numbers, in any order).

    >>> face_mask(np.array([4, 3, 3]), np.array([2, 0])).tolist()
    [True, False, True]
    """
    return np.isin(np.arange(np.asarray(counts).size), faces)


def face_corners(counts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Per face corner (entry of ``indices``), whether it belongs to one of ``faces``.

    >>> face_corners(np.array([4, 3]), np.array([1])).tolist()
    [False, False, False, False, True, True, True]
    """
    return np.repeat(face_mask(counts, faces), counts)


def faces_polygons(counts: np.ndarray, indices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(counts, indices) of ``faces`` alone, in the mesh's face order.

    >>> [part.tolist() for part in faces_polygons(np.array([4, 3]), np.array([0, 1, 2, 3, 2, 1, 4]), np.array([1]))]
    [[3], [2, 1, 4]]
    """
    counts = np.asarray(counts)
    chosen = face_mask(counts, faces)
    return counts[chosen], np.asarray(indices)[np.repeat(chosen, counts)]


def faces_triangles(counts: np.ndarray, indices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """The (t, 3) triangles of ``faces`` of a polygon mesh, in the mesh's face order.

    >>> faces_triangles(np.array([4, 3]), np.array([0, 1, 2, 3, 2, 1, 4]), np.array([0])).tolist()
    [[0, 1, 2], [0, 2, 3]]
    """
    return triangulate(*faces_polygons(counts, indices, faces))


def faces_submesh(counts: np.ndarray, indices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(vertices, triangles) of ``faces``: the mesh vertices they use, sorted, and their triangles over those (indices into it).

    >>> [part.tolist() for part in faces_submesh(np.array([4, 3]), np.array([0, 1, 2, 3, 2, 1, 4]), np.array([1]))]
    [[1, 2, 4], [[1, 0, 2]]]
    """
    triangles = faces_triangles(counts, indices, faces)
    vertices = np.unique(triangles)
    return vertices, np.searchsorted(vertices, triangles)


def _directed_edges(triangles: np.ndarray) -> np.ndarray:
    """Each triangle's three edges (3t, 2), the smaller vertex first."""
    return np.sort(np.asarray(triangles)[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2), axis=1)


def unique_edges(triangles: np.ndarray) -> np.ndarray:
    """The unique undirected edges (e, 2) of triangles, sorted pairs in ``np.unique`` order.

    >>> unique_edges(np.array([[0, 1, 2], [2, 1, 3]])).tolist()
    [[0, 1], [0, 2], [1, 2], [1, 3], [2, 3]]
    """
    return np.unique(_directed_edges(triangles), axis=0)


def border_edges(triangles: np.ndarray) -> np.ndarray:
    """The open edges (e, 2) of triangles, those used by one triangle only, sorted pairs in ``np.unique`` order.

    >>> border_edges(np.array([[0, 1, 2], [2, 1, 3]])).tolist()
    [[0, 1], [0, 2], [1, 3], [2, 3]]
    """
    edges, uses = np.unique(_directed_edges(triangles), axis=0, return_counts=True)
    return edges[uses == 1]


def edge_neighbours(edges: np.ndarray) -> dict[int, list[int]]:
    """Per vertex on ``edges``, the vertices it shares an edge with, in edge order.

    >>> edge_neighbours(np.array([[0, 1], [1, 2]]))
    {0: [1], 1: [0, 2], 2: [1]}
    """
    neighbours: dict[int, list[int]] = {}
    for a, b in np.asarray(edges).tolist():
        neighbours.setdefault(a, []).append(b)
        neighbours.setdefault(b, []).append(a)
    return neighbours
