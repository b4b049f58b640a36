"""Deformed face points for many frames at once, straight from a face stage.

:class:`FaceEvaluator` reads every mesh under a SkelRoot once (rest points
in world space, topology, BlendShapes with their inbetweens) and turns a
(frames × channels) weight matrix into deformed points of every mesh with
one matrix product: sub-shape coefficients (UsdSkel's piecewise-linear rule
for inbetweens, linear extrapolation beyond the end shapes, plus a 1 for
the rest points) times one matrix holding every sub-shape's offsets and
the rest points of all meshes side by side. A single product per chunk
keeps BLAS busy and its per-call cost paid once. It matches
``UsdSkel.BakeSkinning`` to float precision and is several times faster;
use :meth:`FaceEvaluator.iter_evaluate` for long shots so memory stays flat.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
from pxr import Sdf, Usd, UsdGeom, UsdSkel

from ..errors import FaceModelError, StageError
from ..usd.baked_weights import read_baked_weights
from ..visemes.names import PART_ATTRIBUTE


@dataclass(frozen=True, eq=False)
class MeshData:
    """One mesh of a face: rest points (world space) and topology, as float32/int32 arrays."""

    path: str
    part: str
    rest_points: np.ndarray
    face_vertex_counts: np.ndarray
    face_vertex_indices: np.ndarray
    normals: np.ndarray | None
    uvs: np.ndarray | None
    uv_indices: np.ndarray | None


@dataclass(frozen=True, eq=False)
class _ShapeRule:
    """How one channel's weight becomes coefficients of matrix rows that share its sub-shape weights."""

    channel: int  # column of the weight matrix
    breakpoints: np.ndarray  # sorted sub-shape weights, the null shape (0) included
    rows: np.ndarray  # matrix row per breakpoint; -1 for the null shape


class FaceEvaluator:
    """Evaluates a face asset's blend shapes for many frames (see the module docstring)."""

    def __init__(self, channels: Sequence[str], meshes: Sequence[MeshData], matrix: np.ndarray, rules: Sequence[_ShapeRule], animation: UsdSkel.Animation | None):
        self.channels: tuple[str, ...] = tuple(channels)
        self.meshes: tuple[MeshData, ...] = tuple(meshes)
        self._matrix = matrix  # (rows + 1, all mesh points * 3); the last row holds the rest points
        self._rules = tuple(rules)
        ends = np.cumsum([mesh.rest_points.shape[0] * 3 for mesh in self.meshes])
        self._columns = tuple(zip(np.concatenate([[0], ends[:-1]]).tolist(), ends.tolist()))
        self._animation = animation
        # A UsdSkel schema object does not keep its stage alive; the evaluator does.
        self._stage = animation.GetPrim().GetStage() if animation is not None else None

    # -- construction -----------------------------------------------------------------------

    @classmethod
    def from_stage(cls, stage: Usd.Stage, root: str | Sdf.Path | None = None) -> FaceEvaluator:
        """root: a SkelRoot prim path; default: the defaultPrim if it is (or holds) a SkelRoot, else the first SkelRoot."""
        root_prim = find_skel_root(stage, root)
        xforms = UsdGeom.XformCache(Usd.TimeCode.Default())
        mesh_prims = [prim for prim in Usd.PrimRange(root_prim) if prim.IsA(UsdGeom.Mesh)]
        if not mesh_prims:
            raise StageError(f"{root_prim.GetPath()} holds no meshes")
        animation = _bound_animation(stage, mesh_prims)
        shape_names = [mesh_shapes(stage, prim) for prim in mesh_prims]
        if animation is not None:
            channels = list(animation.GetBlendShapesAttr().Get() or [])
        else:
            channels = []
            for shapes in shape_names:
                channels.extend(name for name, _ in shapes if name not in channels)
        column = {name: number for number, name in enumerate(channels)}
        meshes, blocks = [], []
        for prim, shapes in zip(mesh_prims, shape_names):
            data, linear = mesh_data(prim, xforms)
            meshes.append(data)
            blocks.append(_sub_shapes(shapes, column, linear, data.rest_points.shape[0]))
        matrix, rules = _combine(meshes, blocks)
        return cls(channels, meshes, matrix, rules, animation)

    # -- evaluation -------------------------------------------------------------------------

    def evaluate(self, weights: np.ndarray) -> dict[str, np.ndarray]:
        """weights: (frames, len(channels)) float -> {mesh path: (frames, n, 3) float32 deformed points, world space}; inbetweens honoured.

        The arrays are views into one buffer per call (not C-contiguous across
        meshes); ``np.ascontiguousarray`` them where a consumer needs that.
        """
        weights = self._check_weights(weights)
        frames = weights.shape[0]
        out = np.empty((frames, self._matrix.shape[1]), dtype=np.float32)
        np.matmul(self._coefficients(weights), self._matrix, out=out)
        return {mesh.path: out[:, start:stop].reshape(frames, -1, 3) for mesh, (start, stop) in zip(self.meshes, self._columns)}

    def _coefficients(self, weights: np.ndarray) -> np.ndarray:
        """(frames, matrix rows) coefficients: sub-shape weights of every channel, then 1 for the rest row."""
        frames = weights.shape[0]
        coefficients = np.zeros((frames, self._matrix.shape[0]), dtype=np.float32)
        coefficients[:, -1] = 1.0
        for rule in self._rules:
            w = weights[:, rule.channel].astype(np.float64)
            points = rule.breakpoints
            upper = np.clip(np.searchsorted(points, w, side="right"), 1, points.size - 1)
            lower = upper - 1
            alpha = (w - points[lower]) / (points[upper] - points[lower])
            for side, share in ((lower, 1.0 - alpha), (upper, alpha)):
                rows = rule.rows[side]
                real = rows >= 0
                coefficients[np.flatnonzero(real), rows[real]] += share[real].astype(np.float32)
        return coefficients

    def iter_evaluate(self, weights: np.ndarray, chunk_frames: int = 256) -> Iterator[tuple[slice, dict[str, np.ndarray]]]:
        """The same in chunks of frames so memory stays flat for long shots."""
        weights = self._check_weights(weights)
        if chunk_frames < 1:
            raise FaceModelError(f"chunk_frames must be at least 1, got {chunk_frames}")
        for start in range(0, weights.shape[0], chunk_frames):
            frames = slice(start, min(start + chunk_frames, weights.shape[0]))
            yield frames, self.evaluate(weights[frames])

    def animation_weights(self, times: Sequence[float]) -> np.ndarray:
        """(len(times), len(channels)) weights read from the bound SkelAnimation's blendShapeWeights (zeros where unbound)."""
        if self._animation is None:
            return np.zeros((len(times), len(self.channels)), dtype=np.float32)
        return read_baked_weights(self._animation.GetPrim(), times).weights

    def rest_points(self) -> dict[str, np.ndarray]:
        """{mesh path: (n, 3) rest points}."""
        return {mesh.path: mesh.rest_points for mesh in self.meshes}

    def mesh(self, path: str) -> MeshData:
        """The mesh at ``path``."""
        for mesh in self.meshes:
            if mesh.path == str(path):
                return mesh
        raise StageError(f"no evaluated mesh at {path}")

    def _check_weights(self, weights: np.ndarray) -> np.ndarray:
        weights = np.asarray(weights, dtype=np.float32)
        if weights.ndim == 1 and weights.size == len(self.channels):
            weights = weights[np.newaxis]
        if weights.ndim != 2 or weights.shape[1] != len(self.channels):
            raise FaceModelError(f"weights must be (frames, {len(self.channels)}) for channels {self.channels[:4]}..., got {weights.shape}")
        if not np.isfinite(weights).all():
            raise FaceModelError("weights contain NaN or infinity")
        return weights


def find_skel_root(stage: Usd.Stage, root: str | Sdf.Path | None = None) -> Usd.Prim:
    """The SkelRoot to evaluate: ``root`` if given, else the defaultPrim if it is or holds one, else the first one."""
    if root is not None:
        prim = stage.GetPrimAtPath(Sdf.Path(str(root)))
        if not prim or not prim.IsA(UsdSkel.Root):
            raise StageError(f"{root} is not a SkelRoot prim")
        return prim
    default = stage.GetDefaultPrim()
    if default:
        if default.IsA(UsdSkel.Root):
            return default
        for prim in Usd.PrimRange(default):
            if prim.IsA(UsdSkel.Root):
                return prim
    for prim in stage.Traverse():
        if prim.IsA(UsdSkel.Root):
            return prim
    raise StageError("the stage has no SkelRoot")


def _bound_animation(stage: Usd.Stage, mesh_prims: list[Usd.Prim]) -> UsdSkel.Animation | None:
    sources = set()
    for prim in mesh_prims:
        if not prim.HasAPI(UsdSkel.BindingAPI):
            continue
        skeleton = UsdSkel.BindingAPI(prim).GetInheritedSkeleton()
        if not skeleton:
            continue
        source = UsdSkel.BindingAPI(skeleton.GetPrim()).GetInheritedAnimationSource()
        if source and source.IsA(UsdSkel.Animation):
            sources.add(source.GetPath())
    if len(sources) > 1:
        raise StageError(f"meshes are bound to {len(sources)} different animations: {', '.join(map(str, sorted(sources)))}")
    return UsdSkel.Animation(stage.GetPrimAtPath(sources.pop())) if sources else None


def mesh_shapes(stage: Usd.Stage, prim: Usd.Prim) -> list[tuple[str, UsdSkel.BlendShape]]:
    """(name, BlendShape) pairs of a mesh, in skel:blendShapes order; empty when unbound."""
    if not prim.HasAPI(UsdSkel.BindingAPI):
        return []
    binding = UsdSkel.BindingAPI(prim)
    if not binding.GetInheritedSkeleton():
        return []
    names = list(binding.GetBlendShapesAttr().Get() or [])
    targets = binding.GetBlendShapeTargetsRel().GetTargets()
    if len(names) != len(targets):
        raise StageError(f"{prim.GetPath()} has {len(names)} skel:blendShapes but {len(targets)} skel:blendShapeTargets")
    shapes = []
    for name, target in zip(names, targets):
        shape = UsdSkel.BlendShape(stage.GetPrimAtPath(target))
        if not shape:
            raise StageError(f"{prim.GetPath()}: blend shape target {target} is not a BlendShape")
        if shape.GetPrim().IsActive():
            shapes.append((str(name), shape))
    return shapes


def mesh_data(prim: Usd.Prim, xforms: UsdGeom.XformCache) -> tuple[MeshData, np.ndarray]:
    """A mesh's rest points, topology, normals and UVs in world space, and its linear world transform (row vectors)."""
    mesh = UsdGeom.Mesh(prim)
    points = mesh.GetPointsAttr().Get()
    if points is None or len(points) == 0:
        raise StageError(f"{prim.GetPath()} has no points")
    matrix = np.array(xforms.GetLocalToWorldTransform(prim), dtype=np.float64)
    linear, translation = matrix[:3, :3], matrix[3, :3]
    rest = np.asarray(points, dtype=np.float64) @ linear + translation
    counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get() or [], dtype=np.int32)
    indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get() or [], dtype=np.int32)
    normals = mesh.GetNormalsAttr().Get()
    if normals is not None and len(normals) == len(points) and mesh.GetNormalsInterpolation() in (UsdGeom.Tokens.vertex, UsdGeom.Tokens.varying):
        normals = np.asarray(normals, dtype=np.float64) @ np.linalg.inv(linear).T
        normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
        normals = normals.astype(np.float32)
    else:
        normals = None
    uvs = uv_indices = None
    primvar = UsdGeom.PrimvarsAPI(prim).GetPrimvar("st")
    if primvar and primvar.HasValue():
        values = np.asarray(primvar.Get(), dtype=np.float32)
        interpolation = primvar.GetInterpolation()
        if interpolation in (UsdGeom.Tokens.vertex, UsdGeom.Tokens.varying) and not primvar.IsIndexed():
            uvs = values
        elif interpolation == UsdGeom.Tokens.faceVarying:
            uvs = values
            uv_indices = np.asarray(primvar.GetIndices(), dtype=np.int32) if primvar.IsIndexed() else np.arange(len(values), dtype=np.int32)
    part_attribute = prim.GetAttribute(PART_ATTRIBUTE)
    part = str(part_attribute.Get()) if part_attribute and part_attribute.HasValue() else "other"
    data = MeshData(str(prim.GetPath()), part, rest.astype(np.float32), counts, indices, normals, uvs, uv_indices)
    return data, linear


def _sub_shapes(shapes: list[tuple[str, UsdSkel.BlendShape]], column: dict[str, int], linear: np.ndarray, count: int) -> list[tuple[int, list[tuple[float, np.ndarray]]]]:
    """Per driven BlendShape of one mesh: (channel, [(sub-shape weight, dense (n, 3) world offsets)])."""
    entries = []
    for name, shape in shapes:
        if name not in column:
            continue  # a shape the animation does not drive stays at weight 0
        indices = shape.GetPointIndicesAttr().Get()
        indices = np.arange(count) if indices is None or len(indices) == 0 else np.asarray(indices, dtype=np.int64)
        if indices.size and (indices.min() < 0 or indices.max() >= count):
            raise StageError(f"{shape.GetPath()}: pointIndices outside the mesh's {count} points")
        subshapes = [(1.0, shape.GetOffsetsAttr().Get())]
        for inbetween in shape.GetInbetweens():
            weight = inbetween.GetWeight()
            if weight is None or abs(weight) < 1e-6 or abs(weight - 1.0) < 1e-6:
                continue  # UsdSkel skips inbetweens without a valid weight
            subshapes.append((float(weight), inbetween.GetOffsets()))
        dense = []
        for weight, offsets in subshapes:
            offsets = np.asarray(offsets if offsets is not None else [], dtype=np.float64).reshape(-1, 3)
            if offsets.shape[0] != indices.size:
                raise StageError(f"{shape.GetPath()}: {offsets.shape[0]} offsets for {indices.size} points")
            full = np.zeros((count, 3))
            full[indices] = offsets @ linear
            dense.append((weight, full))
        entries.append((column[name], dense))
    return entries


def _combine(meshes: list[MeshData], blocks: list[list[tuple[int, list[tuple[float, np.ndarray]]]]]) -> tuple[np.ndarray, list[_ShapeRule]]:
    """One matrix for all meshes: a row per (channel, sub-shape weights, sub-shape), then the rest row.

    Meshes whose shapes of a channel have the same sub-shape weights share
    that channel's rows (so the coefficients are computed once).
    """
    keys: dict[tuple[int, tuple[float, ...]], list[int]] = {}
    placed = []  # (row, mesh number, dense offsets)
    row_count = 0
    for number, entries in enumerate(blocks):
        for channel, dense in entries:
            order = sorted(range(len(dense)), key=lambda k: dense[k][0])
            weights = tuple(dense[k][0] for k in order)
            key = (channel, weights)
            if key not in keys:
                keys[key] = list(range(row_count, row_count + len(dense)))
                row_count += len(dense)
            for slot, k in enumerate(order):
                placed.append((keys[key][slot], number, dense[k][1]))
    widths = [mesh.rest_points.shape[0] * 3 for mesh in meshes]
    starts = np.concatenate([[0], np.cumsum(widths)[:-1]]).astype(int)
    matrix = np.zeros((row_count + 1, int(sum(widths))), dtype=np.float32)
    for row, number, offsets in placed:
        matrix[row, starts[number] : starts[number] + widths[number]] += offsets.reshape(-1).astype(np.float32)
    for number, mesh in enumerate(meshes):
        matrix[-1, starts[number] : starts[number] + widths[number]] = mesh.rest_points.reshape(-1)
    rules = []
    for (channel, weights), rows in keys.items():
        breakpoints = np.array((0.0, *weights))
        row_of = np.array((-1, *rows))
        ascending = np.argsort(breakpoints, kind="stable")
        rules.append(_ShapeRule(channel, breakpoints[ascending], row_of[ascending]))
    return matrix, rules
