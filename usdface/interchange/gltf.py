"""glTF 2.0 binary (``.glb``): the face's part meshes with morph targets, and the baked animation.

Layout:

- one glTF mesh and one node per part ``Mesh`` of the face (node name = part
  name), one primitive of triangles each, with ``POSITION``, ``NORMAL`` and
  ``TEXCOORD_0`` (when the part has ``st``); vertices are split where a point
  has several UVs (face-varying ``st``);
- one morph target per blend shape of that mesh, in ``skel:blendShapes``
  order, with ``POSITION`` deltas (sparse accessors: only the points a shape
  moves are stored) and ``NORMAL`` deltas when the asset has
  ``normalOffsets``; ``mesh.extras.targetNames`` lists the blend-shape names,
  and ``node.extras.usdface.part`` the part's ``usdface:part`` kind;
- with ``animation=True`` and a shot, one animation ("Shot") with one
  ``weights`` channel per node that has targets, all sampled at the shot's
  frames (``time = frame / fps``, linear between frames) from the baked
  ``blendShapeWeights`` of ``anim.usdc``: the weight of a target at frame k
  is the baked weight of its channel at frame k.

glTF has no inbetween shapes: only each blend shape's full-weight offsets are
exported, so a shape with inbetweens deforms linearly in glTF (its weights are
unchanged). Positions are converted to glTF's metres and +Y up from the
stage's ``metersPerUnit`` and ``upAxis``; normals that the asset does not
author are computed (area-weighted, smooth across UV seams). Materials carry
the UsdPreviewSurface colour, roughness, metallic and opacity.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pygltflib as gl
from pxr import Usd, UsdGeom, UsdShade, UsdSkel

from .. import __version__
from ..errors import StageError
from ..face.model import triangulate, vertex_normals
from ..fileio import atomic_write_bytes
from ..usd.baked_weights import BakedWeights, read_baked_weights
from ..usd.layers import open_stage
from ..usd.shot import FACE_PRIM, ShotPaths, is_shot_folder
from ..visemes.names import GLTF_EXTRAS, PART_ATTRIBUTE

ANIMATION_NAME = "Shot"
_ALIGN = 4


@dataclass(frozen=True)
class _Look:
    colour: tuple[float, float, float]
    roughness: float
    metallic: float
    opacity: float
    double_sided: bool


@dataclass(frozen=True)
class _Part:
    """One part mesh converted to glTF vertices (metres, +Y up)."""

    name: str
    positions: np.ndarray  # (v, 3) float32
    normals: np.ndarray  # (v, 3) float32, unit
    uvs: np.ndarray | None  # (v, 2) float32, glTF convention (v flipped)
    triangles: np.ndarray  # (t, 3) uint32
    target_names: tuple[str, ...]
    target_positions: tuple[np.ndarray, ...]  # (v, 3) float32 each
    target_normals: tuple[np.ndarray, ...] | None
    look: _Look
    kind: str  # the mesh's usdface:part


def _open(source: str | os.PathLike[str] | Usd.Stage) -> tuple[Usd.Stage, Usd.Prim, bool]:
    """The stage, its face SkelRoot and whether it is a shot."""
    if isinstance(source, Usd.Stage):
        stage = source
    else:
        path = Path(source)
        if path.is_dir() or (path.name == "shot.usda" and is_shot_folder(path.parent)):
            paths = ShotPaths.of(path)
            if not is_shot_folder(paths.folder):
                raise StageError(f"{path} is not a usdface shot folder (no shot.usda with usdface layer data)")
            path = paths.shot
        stage = open_stage(path)
    shot_face = stage.GetPrimAtPath(FACE_PRIM)
    if shot_face and shot_face.IsA(UsdSkel.Root):
        return stage, shot_face, True
    root = stage.GetDefaultPrim()
    if not root or not root.IsA(UsdSkel.Root):
        raise StageError(
            f"{stage.GetRootLayer().identifier}: neither a shot ({FACE_PRIM} SkelRoot) nor a face asset (SkelRoot default prim)"
        )
    return stage, root, False


def _axis_matrix(stage: Usd.Stage) -> np.ndarray:
    """(4, 4) row-vector matrix from stage space to glTF metres, +Y up."""
    scale = UsdGeom.GetStageMetersPerUnit(stage)
    matrix = np.eye(4) * scale
    matrix[3, 3] = 1.0
    if UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z:
        rotate = np.array([[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]], dtype=float)  # (x, y, z) -> (x, z, -y)
        matrix = rotate @ matrix
    return matrix


def _look(prim: Usd.Prim, mesh: UsdGeom.Mesh) -> _Look:
    colour, roughness, metallic, opacity = (0.7, 0.7, 0.7), 0.5, 0.0, 1.0
    material, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
    if material:
        shader = material.ComputeSurfaceSource()[0]
        if shader:
            def value(name: str, default: Any) -> Any:
                found = shader.GetInput(name)
                return found.Get() if found and found.Get() is not None else default

            red, green, blue = (float(c) for c in value("diffuseColor", colour))
            colour = (red, green, blue)
            roughness = float(value("roughness", roughness))
            metallic = float(value("metallic", metallic))
            opacity = float(value("opacity", opacity))
    double_sided = bool(mesh.GetDoubleSidedAttr().Get())
    return _Look(colour, roughness, metallic, opacity, double_sided)


def _corner_uvs(prim: Usd.Prim, corners: int, point_of_corner: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(uv values, uv index per corner) of the ``st`` primvar, or None."""
    primvar = UsdGeom.PrimvarsAPI(prim).GetPrimvar("st")
    if not primvar or not primvar.HasValue():
        return None
    values = np.asarray(primvar.Get(), dtype=np.float64).reshape(-1, 2)
    interpolation = primvar.GetInterpolation()
    if interpolation in (UsdGeom.Tokens.vertex, UsdGeom.Tokens.varying):
        per_corner = point_of_corner
    elif interpolation == UsdGeom.Tokens.faceVarying:
        per_corner = np.arange(corners)
    else:
        return None
    if primvar.IsIndexed():
        per_corner = np.asarray(primvar.GetIndices(), dtype=np.int64)[per_corner]
    return values, per_corner


def _dense(count: int, indices: Sequence[int] | None, offsets: npt.ArrayLike) -> np.ndarray:
    values = np.asarray(offsets, dtype=np.float64).reshape(-1, 3)
    dense = np.zeros((count, 3))
    if indices is None or len(indices) == 0:
        dense[: values.shape[0]] = values
    else:
        dense[np.asarray(indices, dtype=np.int64)] = values
    return dense


def _part(stage: Usd.Stage, prim: Usd.Prim, to_gltf: np.ndarray) -> _Part:
    mesh = UsdGeom.Mesh(prim)
    points = np.asarray(mesh.GetPointsAttr().Get(), dtype=np.float64).reshape(-1, 3)
    counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get(), dtype=np.int64)
    indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64)
    if points.size == 0 or counts.size == 0:
        raise StageError(f"{prim.GetPath()}: a part mesh without points or faces cannot be exported")
    matrix = np.asarray(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(Usd.TimeCode.Default())) @ to_gltf
    linear = matrix[:3, :3]
    normal_matrix = np.linalg.inv(linear).T
    normal_matrix /= np.abs(np.linalg.det(normal_matrix)) ** (1 / 3)

    # glTF vertices: one per distinct (point, uv) pair of the face corners.
    uv = _corner_uvs(prim, indices.size, indices)
    keys = np.stack([indices, uv[1] if uv else np.zeros_like(indices)], axis=1)
    unique, corner_vertex = np.unique(keys, axis=0, return_inverse=True)
    corner_vertex = corner_vertex.reshape(-1)
    vertex_point = unique[:, 0]
    triangles = corner_vertex[triangulate(counts, np.arange(indices.size))]
    if mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.leftHanded:
        triangles = triangles[:, ::-1]
    if np.linalg.det(linear) < 0:
        triangles = triangles[:, ::-1]

    authored = mesh.GetNormalsAttr().Get()
    if authored is not None and len(authored) == len(points) and mesh.GetNormalsInterpolation() in (UsdGeom.Tokens.vertex, UsdGeom.Tokens.varying):
        point_normals = np.asarray(authored, dtype=np.float64).reshape(-1, 3)
    else:
        point_normals = vertex_normals(points, triangulate(counts, indices))
        if mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.leftHanded:
            point_normals = -point_normals
    normals = _unit(point_normals[vertex_point] @ normal_matrix)

    names = [str(n) for n in (UsdSkel.BindingAPI(prim).GetBlendShapesAttr().Get() or ())]
    targets = UsdSkel.BindingAPI(prim).GetBlendShapeTargetsRel().GetTargets() if names else []
    if len(targets) != len(names):
        raise StageError(f"{prim.GetPath()}: {len(names)} skel:blendShapes but {len(targets)} skel:blendShapeTargets")
    target_positions, target_normals, any_normals = [], [], False
    for name, target in zip(names, targets):
        shape = UsdSkel.BlendShape(stage.GetPrimAtPath(target))
        if not shape:
            raise StageError(f"{prim.GetPath()}: blend shape {name} targets {target}, which is not a BlendShape")
        point_indices = shape.GetPointIndicesAttr().Get()
        offsets = _dense(len(points), point_indices, shape.GetOffsetsAttr().Get() or ())
        target_positions.append((offsets[vertex_point] @ linear).astype(np.float32))
        normal_offsets = shape.GetNormalOffsetsAttr().Get()
        if normal_offsets is not None and len(normal_offsets):
            any_normals = True
            target_normals.append((_dense(len(points), point_indices, normal_offsets)[vertex_point] @ normal_matrix).astype(np.float32))
        else:
            target_normals.append(np.zeros((vertex_point.size, 3), dtype=np.float32))

    positions = np.concatenate([points[vertex_point], np.ones((vertex_point.size, 1))], axis=1) @ matrix
    uvs = None
    if uv:
        corner_of_vertex = np.zeros(unique.shape[0], dtype=np.int64)
        corner_of_vertex[corner_vertex] = np.arange(corner_vertex.size)
        st = uv[0][uv[1][corner_of_vertex]]
        uvs = np.stack([st[:, 0], 1.0 - st[:, 1]], axis=1).astype(np.float32)
    return _Part(
        prim.GetName(),
        positions[:, :3].astype(np.float32),
        normals,
        uvs,
        triangles.astype(np.uint32),
        tuple(names),
        tuple(target_positions),
        tuple(target_normals) if any_normals else None,
        _look(prim, mesh),
        _part_kind(prim),
    )


def _part_kind(prim: Usd.Prim) -> str:
    attribute = prim.GetAttribute(PART_ATTRIBUTE)
    return str(attribute.Get()) if attribute and attribute.HasValue() else "other"


def _unit(vectors: np.ndarray) -> np.ndarray:
    """Unit float32 vectors; zero ones (points only on degenerate faces) become +Y."""
    length = np.linalg.norm(vectors, axis=1, keepdims=True)
    unit = np.where(length > 1e-12, vectors / np.where(length > 1e-12, length, 1.0), [0.0, 1.0, 0.0]).astype(np.float32)
    return (unit / np.linalg.norm(unit.astype(np.float64), axis=1, keepdims=True)).astype(np.float32)


def _parts(stage: Usd.Stage, face: Usd.Prim) -> list[_Part]:
    to_gltf = _axis_matrix(stage)
    parts = [_part(stage, prim, to_gltf) for prim in Usd.PrimRange(face) if prim.IsA(UsdGeom.Mesh)]
    if not parts:
        raise StageError(f"{face.GetPath()} has no meshes to export")
    return parts


def _bound_animation(stage: Usd.Stage, face: Usd.Prim) -> Usd.Prim | None:
    """The SkelAnimation of the first Skeleton under ``face`` that has one, or None."""
    for prim in Usd.PrimRange(face):
        if not prim.IsA(UsdSkel.Skeleton):
            continue
        sources = UsdSkel.BindingAPI(prim).GetAnimationSourceRel().GetTargets()
        animation = stage.GetPrimAtPath(sources[0]) if sources else None
        if animation and animation.IsA(UsdSkel.Animation):
            return animation
    return None


def _baked_weights(stage: Usd.Stage, face: Usd.Prim, is_shot: bool) -> BakedWeights | None:
    """The weights of the face's bound animation: a shot must have them, a face asset may."""
    animation = _bound_animation(stage, face)
    if animation is None:
        if is_shot:
            raise StageError(f"{stage.GetRootLayer().identifier} has no baked weights to export; run 'usdface bake' first")
        return None
    if not is_shot and not UsdSkel.Animation(animation).GetBlendShapeWeightsAttr().GetNumTimeSamples():
        return None
    return read_baked_weights(animation)


class _Builder:
    """Accessors and buffer views in one binary blob."""

    def __init__(self) -> None:
        self.blob = bytearray()
        self.views: list[gl.BufferView] = []
        self.accessors: list[gl.Accessor] = []

    def view(self, data: np.ndarray, target: int | None = None) -> int:
        self.blob += b"\0" * (-len(self.blob) % _ALIGN)
        raw = np.ascontiguousarray(data).tobytes()
        self.views.append(gl.BufferView(buffer=0, byteOffset=len(self.blob), byteLength=len(raw), target=target))
        self.blob += raw
        return len(self.views) - 1

    def accessor(self, data: np.ndarray, kind: str, target: int | None = None, bounds: bool = False) -> int:
        component = gl.UNSIGNED_INT if data.dtype == np.uint32 else gl.FLOAT
        accessor = gl.Accessor(
            bufferView=self.view(data, target), componentType=component, count=int(data.shape[0]), type=kind
        )
        if bounds:
            flat = data.reshape(data.shape[0], -1)
            accessor.min = [float(v) for v in flat.min(axis=0)]
            accessor.max = [float(v) for v in flat.max(axis=0)]
        self.accessors.append(accessor)
        return len(self.accessors) - 1

    def sparse_vec3(self, dense: np.ndarray) -> int:
        """A VEC3 accessor storing only the non-zero rows (zeros elsewhere)."""
        rows = np.flatnonzero(np.any(dense != 0, axis=1)).astype(np.uint32)
        if rows.size == 0:
            rows = np.array([0], dtype=np.uint32)
        accessor = gl.Accessor(
            byteOffset=None,
            componentType=gl.FLOAT,
            count=int(dense.shape[0]),
            type=gl.VEC3,
            min=[float(v) for v in dense.min(axis=0)],
            max=[float(v) for v in dense.max(axis=0)],
            sparse=gl.Sparse(
                count=int(rows.size),
                indices=gl.AccessorSparseIndices(bufferView=self.view(rows), componentType=gl.UNSIGNED_INT),
                values=gl.AccessorSparseValues(bufferView=self.view(dense[rows].astype(np.float32))),
            ),
        )
        self.accessors.append(accessor)
        return len(self.accessors) - 1


def _material(look: _Look) -> gl.Material:
    material = gl.Material(
        pbrMetallicRoughness=gl.PbrMetallicRoughness(
            baseColorFactor=[*look.colour, look.opacity], metallicFactor=look.metallic, roughnessFactor=look.roughness
        ),
        doubleSided=look.double_sided,
    )
    if look.opacity < 1.0:
        material.alphaMode = gl.BLEND
    return material


def glb_bytes(source: str | os.PathLike[str] | Usd.Stage, *, animation: bool = True) -> bytes:
    """The ``.glb`` of a shot (folder or ``shot.usda``), a face asset file, or an open stage.

    With ``animation=True`` and a shot, the baked weights become one
    animation; a shot that has not been baked raises :class:`StageError`.
    A face asset has no animation to export.
    """
    stage, face, is_shot = _open(source)
    parts = _parts(stage, face)
    baked = _baked_weights(stage, face, is_shot) if animation else None

    builder = _Builder()
    gltf = gl.GLTF2(asset=gl.Asset(version="2.0", generator=f"usdface {__version__}"))
    for part in parts:
        attributes = gl.Attributes(
            POSITION=builder.accessor(part.positions, gl.VEC3, gl.ARRAY_BUFFER, bounds=True),
            NORMAL=builder.accessor(part.normals, gl.VEC3, gl.ARRAY_BUFFER),
        )
        if part.uvs is not None:
            attributes.TEXCOORD_0 = builder.accessor(part.uvs, gl.VEC2, gl.ARRAY_BUFFER)
        targets = []
        for number, offsets in enumerate(part.target_positions):
            target = {"POSITION": builder.sparse_vec3(offsets)}
            if part.target_normals is not None:
                target["NORMAL"] = builder.sparse_vec3(part.target_normals[number])
            targets.append(target)
        gltf.materials.append(_material(part.look))
        primitive = gl.Primitive(
            attributes=attributes,
            indices=builder.accessor(part.triangles.reshape(-1), gl.SCALAR, gl.ELEMENT_ARRAY_BUFFER, bounds=True),
            material=len(gltf.materials) - 1,
            mode=gl.TRIANGLES,
            targets=targets or None,
        )
        mesh = gl.Mesh(name=part.name, primitives=[primitive])
        if part.target_names:
            mesh.weights = [0.0] * len(part.target_names)
            mesh.extras = {"targetNames": list(part.target_names)}
        gltf.meshes.append(mesh)
        gltf.nodes.append(gl.Node(name=part.name, mesh=len(gltf.meshes) - 1, extras={GLTF_EXTRAS: {"part": part.kind}}))
    gltf.scenes.append(gl.Scene(name=face.GetName(), nodes=list(range(len(gltf.nodes)))))
    gltf.scene = 0

    if baked is not None and any(part.target_names for part in parts):
        column = {name: number for number, name in enumerate(baked.channels)}
        times = builder.accessor(baked.seconds.astype(np.float32), gl.SCALAR, bounds=True)
        clip = gl.Animation(name=ANIMATION_NAME)
        for node, part in enumerate(parts):
            if not part.target_names:
                continue
            values = np.zeros((baked.time_codes.size, len(part.target_names)), dtype=np.float32)
            for number, name in enumerate(part.target_names):
                if name in column:
                    values[:, number] = baked.weights[:, column[name]]
            clip.samplers.append(gl.AnimationSampler(input=times, output=builder.accessor(values.reshape(-1), gl.SCALAR), interpolation="LINEAR"))
            clip.channels.append(gl.AnimationChannel(sampler=len(clip.samplers) - 1, target=gl.AnimationChannelTarget(node=node, path=gl.WEIGHTS)))
        gltf.animations.append(clip)

    gltf.bufferViews = builder.views
    gltf.accessors = builder.accessors
    gltf.buffers = [gl.Buffer(byteLength=len(builder.blob))]
    gltf.set_binary_blob(bytes(builder.blob))
    return b"".join(gltf.save_to_bytes())


def export_glb(source: str | os.PathLike[str] | Usd.Stage, path: str | os.PathLike[str], *, animation: bool = True) -> Path:
    """Write :func:`glb_bytes` of ``source`` to ``path`` atomically; returns the path."""
    return atomic_write_bytes(path, glb_bytes(source, animation=animation))


def export_bytes(shot: Path) -> bytes:
    """The registry's exporter: the shot's ``.glb`` with its animation."""
    return glb_bytes(shot)
