"""Face model data: a neutral mesh split into parts, plus sparse targets.

A :class:`FaceModel` holds one vertex array for the whole head (all parts),
polygon topology (quads kept as they are), optional UVs and normals, named
parts (each a set of vertices; every face lies inside one part), named
targets (sparse offsets from the neutral, with optional inbetweens),
landmark vertices and vertex regions. Everything is plain numpy, checked on
construction: a bad array raises :class:`~usdface.errors.FaceModelError`
naming what is wrong.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType

import numpy as np

from ..errors import FaceModelError
from ..visemes.names import PART_KINDS
from .topology import triangulate as triangulate

_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def _check_identifier(name: str, what: str) -> None:
    if not isinstance(name, str) or not _IDENTIFIER.match(name):
        raise FaceModelError(f"{what} name {name!r} is not a valid identifier (letters, digits, underscore)")


def _frozen(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


@dataclass(frozen=True)
class PartLook:
    """The review material of a part (a UsdPreviewSurface)."""

    diffuse: tuple[float, float, float] = (0.6, 0.6, 0.6)
    roughness: float = 0.5
    opacity: float = 1.0
    clearcoat: float = 0.0


@dataclass(frozen=True, eq=False)
class FacePart:
    """A named piece of the head: one USD mesh. ``vertices`` are sorted global indices."""

    name: str
    kind: str
    vertices: np.ndarray
    look: PartLook = PartLook()

    def __post_init__(self) -> None:
        _check_identifier(self.name, "part")
        if self.kind not in PART_KINDS:
            raise FaceModelError(f"part {self.name}: kind {self.kind!r} is not one of {', '.join(PART_KINDS)}")
        vertices = np.asarray(self.vertices)
        if vertices.ndim != 1 or vertices.size == 0 or not np.issubdtype(vertices.dtype, np.integer):
            raise FaceModelError(f"part {self.name}: vertices must be a non-empty 1-D integer array")
        vertices = np.unique(vertices.astype(np.int64))
        object.__setattr__(self, "vertices", _frozen(vertices))


@dataclass(frozen=True, eq=False)
class Inbetween:
    """An inbetween shape of a target: offsets reached at ``weight`` (not 0 or 1)."""

    weight: float
    offsets: np.ndarray


@dataclass(frozen=True, eq=False)
class FaceTarget:
    """A target as sparse offsets from the neutral: ``points[indices] += w * offsets`` at weight w.

    ``inbetweens`` share ``indices``; between and beyond the sub-shape
    weights (0, the inbetweens, 1) offsets are interpolated and extrapolated
    piecewise linearly, as UsdSkel does. ``normal_offsets`` (also on
    ``indices``) are the shape's own normal changes at weight 1, where its
    source file gives them; else the authoring computes them.
    """

    name: str
    indices: np.ndarray
    offsets: np.ndarray
    inbetweens: tuple[Inbetween, ...] = ()
    normal_offsets: np.ndarray | None = None

    def __post_init__(self) -> None:
        _check_identifier(self.name, "target")
        indices = np.asarray(self.indices)
        if indices.ndim != 1 or (indices.size and not np.issubdtype(indices.dtype, np.integer)):
            raise FaceModelError(f"target {self.name}: indices must be a 1-D integer array")
        indices = indices.astype(np.int64)
        offsets = _as_offsets(self.offsets, indices.size, f"target {self.name}")
        if np.unique(indices).size != indices.size:
            raise FaceModelError(f"target {self.name}: repeated vertex indices")
        order = np.argsort(indices, kind="stable")
        inbetweens = []
        seen = set()
        for inbetween in self.inbetweens:
            weight = float(inbetween.weight)
            if not np.isfinite(weight) or abs(weight) < 1e-6 or abs(weight - 1.0) < 1e-6:
                raise FaceModelError(f"target {self.name}: inbetween weight {weight} must be finite and not 0 or 1")
            if weight in seen:
                raise FaceModelError(f"target {self.name}: two inbetweens at weight {weight}")
            seen.add(weight)
            values = _as_offsets(inbetween.offsets, indices.size, f"target {self.name} inbetween {weight}")
            inbetweens.append(Inbetween(weight, _frozen(values[order])))
        inbetweens.sort(key=lambda item: item.weight)
        if self.normal_offsets is not None:
            normals = _as_offsets(self.normal_offsets, indices.size, f"target {self.name} normal offsets")
            object.__setattr__(self, "normal_offsets", _frozen(normals[order]))
        object.__setattr__(self, "indices", _frozen(indices[order]))
        object.__setattr__(self, "offsets", _frozen(offsets[order]))
        object.__setattr__(self, "inbetweens", tuple(inbetweens))

    def scaled(self, modifier: float) -> FaceTarget:
        """The same target with every offset multiplied by ``modifier`` (eq. 7.3's M).

        Scaled points no longer match the source's normal offsets, so a scaled target has none.
        """
        return FaceTarget(
            self.name,
            self.indices,
            self.offsets * modifier,
            tuple(Inbetween(item.weight, item.offsets * modifier) for item in self.inbetweens),
            self.normal_offsets if modifier == 1.0 else None,
        )

    def offsets_at(self, weight: float) -> np.ndarray:
        """The (k, 3) offsets at ``weight``, inbetweens honoured (UsdSkel's rule)."""
        weights = [0.0, *(item.weight for item in self.inbetweens), 1.0]
        shapes = [np.zeros_like(self.offsets), *(item.offsets for item in self.inbetweens), self.offsets]
        order = np.argsort(weights)
        weights = [weights[i] for i in order]
        shapes = [shapes[i] for i in order]
        upper = int(np.clip(np.searchsorted(weights, weight, side="right"), 1, len(weights) - 1))
        alpha = (weight - weights[upper - 1]) / (weights[upper] - weights[upper - 1])
        return (1.0 - alpha) * shapes[upper - 1] + alpha * shapes[upper]


def _as_offsets(values: np.ndarray, count: int, what: str) -> np.ndarray:
    values = np.asarray(values, dtype=np.float64)
    if values.shape != (count, 3):
        raise FaceModelError(f"{what}: offsets must be ({count}, 3), got {values.shape}")
    if not np.isfinite(values).all():
        raise FaceModelError(f"{what}: offsets contain NaN or infinity")
    return values


@dataclass(frozen=True, eq=False)
class FaceModel:
    """A face: neutral points, topology, parts, targets, landmarks and regions.

    ``uvs`` are per vertex when ``uv_indices`` is None (then ``len(uvs)``
    equals the vertex count), else face-varying: one index into ``uvs`` per
    face corner. Landmarks map a name to one vertex, regions to a vertex set.

    >>> import numpy as np
    >>> quad = FaceModel("quad", np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]]), [4], [0, 1, 2, 3],
    ...                  parts=(FacePart("Skin", "skin", np.arange(4)),),
    ...                  targets=(FaceTarget("lift", [2], [[0, 0, 1.0]]),))
    >>> quad.target_points("lift")[2].tolist()
    [1.0, 1.0, 1.0]
    """

    name: str
    points: np.ndarray
    face_vertex_counts: np.ndarray
    face_vertex_indices: np.ndarray
    parts: tuple[FacePart, ...]
    targets: tuple[FaceTarget, ...] = ()
    uvs: np.ndarray | None = None
    uv_indices: np.ndarray | None = None
    normals: np.ndarray | None = None
    landmarks: Mapping[str, int] = field(default_factory=dict)
    regions: Mapping[str, np.ndarray] = field(default_factory=dict)
    metadata: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        points = np.asarray(self.points, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] == 0:
            raise FaceModelError(f"{self.name}: points must be a non-empty (n, 3) array, got {points.shape}")
        if not np.isfinite(points).all():
            raise FaceModelError(f"{self.name}: points contain NaN or infinity")
        count = points.shape[0]
        counts, indices = _check_topology(self.name, self.face_vertex_counts, self.face_vertex_indices, count)
        object.__setattr__(self, "points", _frozen(points))
        object.__setattr__(self, "face_vertex_counts", _frozen(counts))
        object.__setattr__(self, "face_vertex_indices", _frozen(indices))
        object.__setattr__(self, "parts", tuple(self.parts))
        object.__setattr__(self, "targets", tuple(self.targets))
        self._check_parts(count)
        self._check_targets(count)
        self._check_uvs_and_normals(count)
        landmarks = {str(name): int(index) for name, index in dict(self.landmarks).items()}
        for name, index in landmarks.items():
            if not 0 <= index < count:
                raise FaceModelError(f"{self.name}: landmark {name} = {index} is outside the {count} vertices")
        regions = {}
        for name, vertices in dict(self.regions).items():
            vertices = np.unique(np.asarray(vertices, dtype=np.int64))
            if vertices.size == 0 or vertices[0] < 0 or vertices[-1] >= count:
                raise FaceModelError(f"{self.name}: region {name} is empty or outside the {count} vertices")
            regions[str(name)] = _frozen(vertices)
        object.__setattr__(self, "landmarks", MappingProxyType(landmarks))
        object.__setattr__(self, "regions", MappingProxyType(regions))
        object.__setattr__(self, "metadata", MappingProxyType({str(k): str(v) for k, v in dict(self.metadata).items()}))

    def __repr__(self) -> str:
        return f"FaceModel({self.name!r}: {self.vertex_count} vertices, {len(self.parts)} parts, {len(self.targets)} targets)"

    # -- checks ---------------------------------------------------------------------------------

    def _check_parts(self, count: int) -> None:
        if not self.parts:
            raise FaceModelError(f"{self.name}: a face model needs at least one part")
        owner = np.full(count, -1, dtype=np.int64)
        names = set()
        for number, part in enumerate(self.parts):
            if part.name in names:
                raise FaceModelError(f"{self.name}: two parts named {part.name}")
            names.add(part.name)
            if part.vertices[-1] >= count:
                raise FaceModelError(f"{self.name}: part {part.name} has vertex {part.vertices[-1]} beyond the {count} vertices")
            if (owner[part.vertices] >= 0).any():
                raise FaceModelError(f"{self.name}: part {part.name} shares vertices with another part")
            owner[part.vertices] = number
        if (owner < 0).any():
            raise FaceModelError(f"{self.name}: {int((owner < 0).sum())} vertices belong to no part (first: {int(np.argmax(owner < 0))})")
        corner_owner = owner[self.face_vertex_indices]
        starts = self.face_starts()
        low = np.minimum.reduceat(corner_owner, starts)
        high = np.maximum.reduceat(corner_owner, starts)
        if (low != high).any():
            face = int(np.argmax(low != high))
            raise FaceModelError(f"{self.name}: face {face} spans two parts ({self.parts[low[face]].name}, {self.parts[high[face]].name})")
        object.__setattr__(self, "_vertex_part", _frozen(owner))
        object.__setattr__(self, "_face_part", _frozen(low))

    def _check_targets(self, count: int) -> None:
        names = set()
        for target in self.targets:
            if target.name in names:
                raise FaceModelError(f"{self.name}: two targets named {target.name}")
            names.add(target.name)
            if target.indices.size and (target.indices[0] < 0 or target.indices[-1] >= count):
                raise FaceModelError(f"{self.name}: target {target.name} moves vertices outside the {count} vertices")

    def _check_uvs_and_normals(self, count: int) -> None:
        if self.uvs is not None:
            uvs = np.asarray(self.uvs, dtype=np.float64)
            if uvs.ndim != 2 or uvs.shape[1] != 2 or not np.isfinite(uvs).all():
                raise FaceModelError(f"{self.name}: uvs must be a finite (m, 2) array")
            object.__setattr__(self, "uvs", _frozen(uvs))
            if self.uv_indices is None:
                if uvs.shape[0] != count:
                    raise FaceModelError(f"{self.name}: per-vertex uvs need {count} rows, got {uvs.shape[0]}")
            else:
                uv_indices = np.asarray(self.uv_indices, dtype=np.int64)
                if uv_indices.shape != self.face_vertex_indices.shape:
                    raise FaceModelError(f"{self.name}: uv_indices need one entry per face corner ({self.face_vertex_indices.size})")
                if uv_indices.size and (uv_indices.min() < 0 or uv_indices.max() >= uvs.shape[0]):
                    raise FaceModelError(f"{self.name}: uv_indices outside the {uvs.shape[0]} uvs")
                object.__setattr__(self, "uv_indices", _frozen(uv_indices))
        elif self.uv_indices is not None:
            raise FaceModelError(f"{self.name}: uv_indices given without uvs")
        if self.normals is not None:
            normals = np.asarray(self.normals, dtype=np.float64)
            if normals.shape != (count, 3) or not np.isfinite(normals).all():
                raise FaceModelError(f"{self.name}: normals must be a finite ({count}, 3) array")
            object.__setattr__(self, "normals", _frozen(normals))

    # -- queries --------------------------------------------------------------------------------

    @property
    def vertex_count(self) -> int:
        """Number of vertices of the whole head."""
        return int(self.points.shape[0])

    @property
    def target_names(self) -> tuple[str, ...]:
        """Target names in model order."""
        return tuple(target.name for target in self.targets)

    def target(self, name: str) -> FaceTarget:
        """The target called ``name``."""
        for target in self.targets:
            if target.name == name:
                return target
        raise FaceModelError(f"{self.name} has no target {name!r} (it has {len(self.targets)}: {', '.join(self.target_names[:8])}...)")

    def part(self, name: str) -> FacePart:
        """The part called ``name``."""
        for part in self.parts:
            if part.name == name:
                return part
        raise FaceModelError(f"{self.name} has no part {name!r}")

    def face_starts(self) -> np.ndarray:
        """Index of each face's first corner in ``face_vertex_indices``."""
        return np.concatenate(([0], np.cumsum(self.face_vertex_counts)[:-1])).astype(np.int64)

    def part_faces(self, part: FacePart | str) -> np.ndarray:
        """Indices of the faces lying in ``part``."""
        number = self.parts.index(self.part(part) if isinstance(part, str) else part)
        return np.flatnonzero(self._face_part == number)  # type: ignore[attr-defined]

    def vertex_parts(self) -> np.ndarray:
        """For each vertex, the index of its part in :attr:`parts`."""
        return self._vertex_part  # type: ignore[attr-defined]

    def target_points(self, name: str, weight: float = 1.0) -> np.ndarray:
        """Dense (n, 3) points with target ``name`` at ``weight`` (eq. 7.3 at weight 1)."""
        target = self.target(name)
        points = self.points.copy()
        points[target.indices] += target.offsets_at(weight)
        return points

    def lip_gap(self, points: np.ndarray) -> np.ndarray:
        """Signed vertical distance (upper minus lower) between the inner lip centres; (..., n, 3) -> (...)."""
        points = np.asarray(points)
        upper, lower = self.landmark("upperLipCentre"), self.landmark("lowerLipCentre")
        return points[..., upper, 1] - points[..., lower, 1]

    def landmark(self, name: str) -> int:
        """The vertex index of landmark ``name``."""
        if name not in self.landmarks:
            raise FaceModelError(f"{self.name} has no landmark {name!r}")
        return self.landmarks[name]

    def region(self, name: str) -> np.ndarray:
        """The vertex indices of region ``name``."""
        if name not in self.regions:
            raise FaceModelError(f"{self.name} has no region {name!r}")
        return self.regions[name]

    def size(self) -> float:
        """The diagonal of the neutral's bounding box (the head size)."""
        return float(np.linalg.norm(self.points.max(axis=0) - self.points.min(axis=0)))

    def with_changes(self, **changes: object) -> FaceModel:
        """A copy with some fields replaced (validated again)."""
        return replace(self, **changes)  # type: ignore[arg-type]


def _check_topology(name: str, counts: np.ndarray, indices: np.ndarray, vertex_count: int) -> tuple[np.ndarray, np.ndarray]:
    counts = np.asarray(counts)
    indices = np.asarray(indices)
    if counts.ndim != 1 or counts.size == 0 or not np.issubdtype(counts.dtype, np.integer):
        raise FaceModelError(f"{name}: face_vertex_counts must be a non-empty 1-D integer array")
    if indices.ndim != 1 or not np.issubdtype(indices.dtype, np.integer):
        raise FaceModelError(f"{name}: face_vertex_indices must be a 1-D integer array")
    counts = counts.astype(np.int64)
    indices = indices.astype(np.int64)
    if (counts < 3).any():
        raise FaceModelError(f"{name}: face {int(np.argmax(counts < 3))} has fewer than 3 vertices")
    if int(counts.sum()) != indices.size:
        raise FaceModelError(f"{name}: face_vertex_counts sum to {int(counts.sum())} but there are {indices.size} face_vertex_indices")
    if indices.min() < 0 or indices.max() >= vertex_count:
        raise FaceModelError(f"{name}: face_vertex_indices outside the {vertex_count} vertices")
    starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
    face_of_corner = np.repeat(np.arange(counts.size), counts)
    following = np.arange(indices.size) + 1
    ends = starts + counts
    following[ends - 1] = starts  # the corner after a face's last corner is its first
    repeated = indices == indices[following]
    if repeated.any():
        face = int(face_of_corner[np.argmax(repeated)])
        raise FaceModelError(f"{name}: face {face} is degenerate (repeats vertex {int(indices[np.argmax(repeated)])})")
    return counts, indices


def vertex_normals(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals of a triangle mesh: (n, 3) points -> (n, 3)."""
    points = np.asarray(points, dtype=np.float64)
    a, b, c = (points[triangles[:, k]] for k in range(3))
    face_normals = np.cross(b - a, c - a)
    normals = np.zeros_like(points)
    for k in range(3):
        for axis in range(3):
            normals[:, axis] += np.bincount(triangles[:, k], weights=face_normals[:, axis], minlength=points.shape[0])
    length = np.linalg.norm(normals, axis=-1, keepdims=True)
    return np.divide(normals, length, out=np.zeros_like(normals), where=length > 0)
