"""Reading a head's meshes and BlendShapes from a USD file (``.usd``, ``.usda``, ``.usdc``).

Every mesh under the stage's face SkelRoot (the default prim, or the first
SkelRoot) becomes a :class:`ShapedMesh` in world space, read as
:class:`~usdface.face.evaluator.FaceEvaluator` reads it. Each bound
BlendShape keeps its ``skel:blendShapes`` name, with its inbetweens and
``normalOffsets``, and the mesh's bound UsdPreviewSurface gives its part's
look; points are converted from the stage's ``metersPerUnit``
and up axis to centimetres, +Y up.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from pxr import Usd, UsdGeom, UsdSkel

from ..errors import FaceModelError, StageError
from ..usd.layers import open_stage
from ..usd.materials import bound_surface_look
from ..visemes.names import PART_ATTRIBUTE
from .evaluator import find_skel_root, mesh_data, mesh_shapes
from .model import PartLook
from .shaped_meshes import MeshShape, ShapedMesh, to_face_space

#: The ``to_face_space`` scale that leaves directions (normals) unscaled.
_DIRECTION_UNITS = 0.01


def read_usd_head(path: str | os.PathLike[str]) -> tuple[tuple[ShapedMesh, ...], dict[str, str]]:
    """The meshes of the USD head at ``path`` with their BlendShapes, and each mesh's ``usdface:part`` where it has one."""
    stage = open_stage(Path(path))
    try:
        root = find_skel_root(stage)
    except StageError:
        root = stage.GetDefaultPrim() or stage.GetPseudoRoot()
    up_axis = str(UsdGeom.GetStageUpAxis(stage))
    meters = float(UsdGeom.GetStageMetersPerUnit(stage))
    xforms = UsdGeom.XformCache(Usd.TimeCode.Default())
    meshes, kinds = [], {}
    for prim in Usd.PrimRange(root):
        if not prim.IsA(UsdGeom.Mesh) or UsdGeom.Imageable(prim).ComputeVisibility() == UsdGeom.Tokens.invisible:
            continue
        if UsdGeom.Imageable(prim).ComputePurpose() in (UsdGeom.Tokens.guide, UsdGeom.Tokens.proxy):
            continue
        data, linear = mesh_data(prim, xforms)
        if data.face_vertex_counts.size == 0:
            continue
        count = data.rest_points.shape[0]
        shapes = tuple(_shape(name, shape, linear, count, up_axis, meters) for name, shape in mesh_shapes(stage, prim))
        name = prim.GetName()
        meshes.append(ShapedMesh(
            name,
            to_face_space(data.rest_points, meters, up_axis),
            data.face_vertex_counts.astype(np.int64),
            data.face_vertex_indices.astype(np.int64),
            None if data.normals is None else to_face_space(data.normals, _DIRECTION_UNITS, up_axis),
            None if data.uvs is None else data.uvs.astype(np.float64),
            None if data.uv_indices is None else data.uv_indices.astype(np.int64),
            shapes,
            _look(prim),
        ))
        if prim.GetAttribute(PART_ATTRIBUTE).HasValue():
            kinds[name] = data.part
    if not meshes:
        raise FaceModelError(f"{path}: no visible mesh under {root.GetPath()}")
    return tuple(meshes), kinds


def _shape(name: str, shape: UsdSkel.BlendShape, linear: np.ndarray, count: int, up_axis: str, meters: float) -> MeshShape:
    """One BlendShape, dense over its mesh, in world space and face units."""
    indices = shape.GetPointIndicesAttr().Get()
    indices = np.arange(count) if indices is None or len(indices) == 0 else np.asarray(indices, dtype=np.int64)
    if indices.size and (indices.min() < 0 or indices.max() >= count):
        raise FaceModelError(f"{shape.GetPath()}: pointIndices outside the mesh's {count} points")
    normal_matrix = np.linalg.inv(linear).T

    def dense(values: object, what: str, matrix: np.ndarray) -> np.ndarray:
        array = np.asarray(values if values is not None else [], dtype=np.float64).reshape(-1, 3)
        if array.shape[0] != indices.size:
            raise FaceModelError(f"{shape.GetPath()}: {array.shape[0]} {what} for {indices.size} points")
        full = np.zeros((count, 3))
        full[indices] = array @ matrix
        return full

    offsets = to_face_space(dense(shape.GetOffsetsAttr().Get(), "offsets", linear), meters, up_axis)
    normals = shape.GetNormalOffsetsAttr().Get()
    normal_offsets = None
    if normals is not None and len(normals):
        normal_offsets = to_face_space(dense(normals, "normalOffsets", normal_matrix), _DIRECTION_UNITS, up_axis)
    inbetweens = []
    for inbetween in shape.GetInbetweens():
        weight = inbetween.GetWeight()
        if weight is None or abs(weight) < 1e-6 or abs(weight - 1.0) < 1e-6:
            continue  # UsdSkel skips inbetweens without a valid weight
        inbetweens.append((float(weight), to_face_space(dense(inbetween.GetOffsets(), "inbetween offsets", linear), meters, up_axis)))
    return MeshShape(name, offsets, normal_offsets, tuple(inbetweens))


def _look(prim: Usd.Prim) -> PartLook | None:
    """The part look of the UsdPreviewSurface bound to ``prim`` (its constant colour, roughness and opacity), where there is one."""
    look = bound_surface_look(prim)
    if look is None:
        return None
    colour = PartLook().diffuse
    if look.diffuse is not None:
        red, green, blue = (min(max(c, 0.0), 1.0) for c in look.diffuse)
        colour = (red, green, blue)
    roughness = look.roughness if look.roughness is not None else PartLook().roughness
    return PartLook(colour, min(max(roughness, 0.0), 1.0), min(max(look.opacity, 0.0), 1.0))
