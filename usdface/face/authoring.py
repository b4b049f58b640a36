"""Writing a :class:`~usdface.face.model.FaceModel` as a UsdSkel face asset.

Layout (see the project README): the default prim is a ``SkelRoot``
(kind component) holding a joint-less ``Skeleton`` "Skel" bound to a
``SkelAnimation`` "Anim" (all weights 0), one ``Mesh`` per part with
``SkelBindingAPI``, ``skel:blendShapes``/``skel:blendShapeTargets`` and
sparse ``BlendShape`` children (offsets, pointIndices, normalOffsets,
inbetweens), a ``usdface:part`` token and a UsdPreviewSurface material per
part (a lash card's opacity read from its ``displayOpacity`` primvar, a
procedural alpha from root to tip). A target that moves several parts gets one BlendShape of the same
name on each mesh it moves. Landmarks and regions are stored on the mesh
holding them as ``usdface:landmark:<name>`` / ``usdface:region:<name>``
(local point indices).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from pxr import Gf, Kind, Sdf, Usd, UsdGeom, UsdSkel, Vt

from ..usd.layers import save_layer
from ..visemes.names import LANDMARK_PREFIX, PART_ATTRIBUTE, REGION_PREFIX
from .model import FaceModel, FacePart, FaceTarget, vertex_normals
from .topology import face_corners, triangulate
from .transfer import scale_targets

if TYPE_CHECKING:  # imported where materials are authored: it loads USD's shader registry
    from pxr import UsdShade

log = logging.getLogger(__name__)

ROOT_NAME = "Face"
SKELETON_NAME = "Skel"
ANIMATION_NAME = "Anim"
LOOKS_NAME = "Looks"
METERS_PER_UNIT = 0.01
#: Normal offsets smaller than this are not stored.
NORMAL_TOLERANCE = 1e-3
#: Where a shape without inbetweens of its own gets one that only refines its normals
#: (its points are exactly halfway), so normals stay close at partial weights.
NORMAL_INBETWEEN = 0.5
#: ... when blending the end shape's normal offsets linearly would be off by more than this (degrees) there.
NORMAL_INBETWEEN_ANGLE = 1.0
#: The primvar lash cards carry their procedural alpha in (UsdGeom's viewport opacity primvar).
CARD_ALPHA_PRIMVAR = "displayOpacity"


@dataclass(frozen=True)
class _MeshPiece:
    """One part's local arrays, ready to author."""

    part: FacePart
    points: np.ndarray
    counts: np.ndarray
    indices: np.ndarray
    triangles: np.ndarray
    normals: np.ndarray | None  # None: leave normals out
    computed_normals: np.ndarray | None
    uvs: np.ndarray | None
    uv_indices: np.ndarray | None


def write_face_asset(
    model: FaceModel,
    path: str | os.PathLike[str],
    modifier: float = 1.0,
    per_target_modifier: Mapping[str, float] | None = None,
    normals: bool = True,
) -> Path:
    """Write ``model`` as a face asset at ``path`` (.usda/.usdc/.usd), offsets scaled by M (eq. 7.3).

    ``normals``: author vertex normals (the model's own, else computed
    from the rest points) and BlendShape ``normalOffsets`` on every mesh,
    with ``subdivisionScheme = "none"`` (the default, what asset
    validators ask for); False leaves normals out and authors the meshes
    as Catmull-Clark cages, so viewers and renderers derive normals from
    the limit surface. Returns the path written; the file appears
    atomically.
    """
    model = scale_targets(model, modifier, per_target_modifier)
    stage = Usd.Stage.CreateInMemory()
    build_face_stage(stage, model, modifier=modifier, normals=bool(normals))
    target = save_layer(stage.GetRootLayer(), path)
    log.info("wrote face asset %s (%d parts, %d targets)", target, len(model.parts), len(model.targets))
    return target


def build_face_stage(stage: Usd.Stage, model: FaceModel, modifier: float = 1.0, normals: bool = True) -> UsdSkel.Root:
    """Author ``model`` (offsets as they are) into ``stage``'s edit target; returns the SkelRoot.

    ``normals``: as for :func:`write_face_asset`.
    """
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, METERS_PER_UNIT)
    layer = stage.GetRootLayer()
    layer.documentation = f"usdface face asset: {model.name}"
    layer.customLayerData = {"usdface": {"faceModel": model.name, "modifier": float(modifier), **dict(model.metadata)}}
    root_path = Sdf.Path.absoluteRootPath.AppendChild(ROOT_NAME)
    root = UsdSkel.Root.Define(stage, root_path)
    Usd.ModelAPI(root.GetPrim()).SetKind(Kind.Tokens.component)
    stage.SetDefaultPrim(root.GetPrim())

    skeleton = UsdSkel.Skeleton.Define(stage, root_path.AppendChild(SKELETON_NAME))
    skeleton.CreateJointsAttr().Set(Vt.TokenArray([]))
    animation = UsdSkel.Animation.Define(stage, root_path.AppendChild(ANIMATION_NAME))
    animation.CreateBlendShapesAttr().Set(Vt.TokenArray(list(model.target_names)))
    animation.CreateBlendShapeWeightsAttr().Set(Vt.FloatArray(len(model.targets)))
    UsdSkel.BindingAPI.Apply(skeleton.GetPrim()).CreateAnimationSourceRel().SetTargets([animation.GetPath()])

    looks = UsdGeom.Scope.Define(stage, root_path.AppendChild(LOOKS_NAME))
    pieces = [_piece(model, part, normals) for part in model.parts]
    skin = np.concatenate([model.points[part.vertices] for part in model.parts if part.kind == "skin"] or [model.points])
    owner = model.vertex_parts()
    orphan_part = _first_skin_part(model)
    lows, highs = [], []
    for number, piece in enumerate(pieces):
        alpha = card_alpha(piece.points, piece.triangles, skin) if piece.part.kind == "lashes" else None
        mesh = _author_mesh(stage, root_path, piece, skeleton, looks.GetPath(), alpha)
        shapes = []
        for target in model.targets:
            local = _local_target(target, piece, owner, number)
            if local is None and not target.indices.size and number == orphan_part:
                local = _empty_target(target, piece.points.shape[0])
            if local is not None:
                shapes.append(_author_blend_shape(stage, mesh, piece, local))
        binding = UsdSkel.BindingAPI(mesh.GetPrim())
        binding.CreateBlendShapesAttr().Set(Vt.TokenArray([name for name, _ in shapes]))
        binding.CreateBlendShapeTargetsRel().SetTargets([shape_path for _, shape_path in shapes])
        _author_labels(mesh.GetPrim(), model, piece)
        lows.append(piece.points.min(axis=0))
        highs.append(piece.points.max(axis=0))
    extent = Vt.Vec3fArray([Gf.Vec3f(*np.min(lows, axis=0).tolist()), Gf.Vec3f(*np.max(highs, axis=0).tolist())])
    UsdGeom.ModelAPI(root.GetPrim()).SetExtentsHint(extent)
    return root


def _first_skin_part(model: FaceModel) -> int:
    for number, part in enumerate(model.parts):
        if part.kind == "skin":
            return number
    return 0


def _piece(model: FaceModel, part: FacePart, normals: bool) -> _MeshPiece:
    faces = model.part_faces(part)
    corner_mask = face_corners(model.face_vertex_counts, faces)
    counts = model.face_vertex_counts[faces]
    indices = np.searchsorted(part.vertices, model.face_vertex_indices[corner_mask])
    points = model.points[part.vertices]
    triangles = triangulate(counts, indices)
    computed = vertex_normals(points, triangles) if normals else None
    rest_normals = (model.normals[part.vertices] if model.normals is not None else computed) if normals else None
    uvs = uv_indices = None
    if model.uvs is not None:
        if model.uv_indices is None:
            uvs = model.uvs[part.vertices]
        else:
            used, uv_indices = np.unique(model.uv_indices[corner_mask], return_inverse=True)
            uvs = model.uvs[used]
    return _MeshPiece(part, points, counts, indices, triangles, rest_normals, computed, uvs, uv_indices)


def card_alpha(points: np.ndarray, triangles: np.ndarray, skin: np.ndarray) -> np.ndarray:
    """Per-vertex opacity of hair cards (lashes): opaque at the root, fading out toward the tip.

    Each connected card's root is where it is nearest the ``skin`` points;
    t runs from 0 there to 1 at its farthest vertex, and the opacity is
    0.95 * (1 - smoothstep(0.15, 1, t)), a card's own cut-out texture
    being absent.
    """
    nearest = np.empty(points.shape[0])
    for start in range(0, points.shape[0], 256):
        block = points[start : start + 256]
        nearest[start : start + 256] = np.sqrt(((block[:, None, :] - skin[None, :, :]) ** 2).sum(axis=-1).min(axis=1))
    card = np.arange(points.shape[0])
    while True:  # label each card by the smallest vertex index it holds
        lowest = card[triangles].min(axis=1)
        moved = card.copy()
        for k in range(3):
            np.minimum.at(moved, triangles[:, k], lowest)
        moved = moved[moved]
        if np.array_equal(moved, card):
            break
        card = moved
    low = np.full(points.shape[0], np.inf)
    high = np.full(points.shape[0], -np.inf)
    np.minimum.at(low, card, nearest)
    np.maximum.at(high, card, nearest)
    t = (nearest - low[card]) / np.maximum(high[card] - low[card], 1e-9)
    ramp = np.clip((t - 0.15) / 0.85, 0.0, 1.0)
    return 0.95 * (1.0 - ramp * ramp * (3.0 - 2.0 * ramp))


def _author_mesh(
    stage: Usd.Stage, root_path: Sdf.Path, piece: _MeshPiece, skeleton: UsdSkel.Skeleton, looks_path: Sdf.Path, alpha: np.ndarray | None = None
) -> UsdGeom.Mesh:
    from pxr import UsdShade

    part = piece.part
    mesh = UsdGeom.Mesh.Define(stage, root_path.AppendChild(part.name))
    mesh.CreatePointsAttr().Set(Vt.Vec3fArray.FromNumpy(piece.points.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr().Set(Vt.IntArray.FromNumpy(piece.counts.astype(np.int32)))
    mesh.CreateFaceVertexIndicesAttr().Set(Vt.IntArray.FromNumpy(piece.indices.astype(np.int32)))
    if piece.normals is not None:
        mesh.CreateNormalsAttr().Set(Vt.Vec3fArray.FromNumpy(piece.normals.astype(np.float32)))
        mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
        mesh.CreateSubdivisionSchemeAttr().Set(UsdGeom.Tokens.none)
    else:
        # A cage: the limit surface gives the normals; open borders (lip slit,
        # lash cards, sockets) keep their corners where the cage puts them.
        mesh.CreateSubdivisionSchemeAttr().Set(UsdGeom.Tokens.catmullClark)
        mesh.CreateInterpolateBoundaryAttr().Set(UsdGeom.Tokens.edgeAndCorner)
    mesh.CreateDoubleSidedAttr().Set(part.kind in ("lashes", "mouth"))
    low, high = piece.points.min(axis=0), piece.points.max(axis=0)
    mesh.CreateExtentAttr().Set(Vt.Vec3fArray([Gf.Vec3f(*low.tolist()), Gf.Vec3f(*high.tolist())]))
    if piece.uvs is not None:
        primvars = UsdGeom.PrimvarsAPI(mesh)
        interpolation = UsdGeom.Tokens.vertex if piece.uv_indices is None else UsdGeom.Tokens.faceVarying
        st = primvars.CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, interpolation)
        st.Set(Vt.Vec2fArray.FromNumpy(piece.uvs.astype(np.float32)))
        if piece.uv_indices is not None:
            st.SetIndices(Vt.IntArray.FromNumpy(piece.uv_indices.astype(np.int32)))
    if alpha is not None:
        opacity = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(CARD_ALPHA_PRIMVAR, Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex)
        values, index = np.unique(alpha.astype(np.float32), return_inverse=True)
        opacity.Set(Vt.FloatArray.FromNumpy(values))
        opacity.SetIndices(Vt.IntArray.FromNumpy(index.reshape(-1).astype(np.int32)))
    prim = mesh.GetPrim()
    prim.CreateAttribute(PART_ATTRIBUTE, Sdf.ValueTypeNames.Token, custom=True, variability=Sdf.VariabilityUniform).Set(part.kind)
    binding = UsdSkel.BindingAPI.Apply(prim)
    binding.CreateSkeletonRel().SetTargets([skeleton.GetPath()])
    material = _author_material(stage, looks_path, piece.part, alpha is not None)
    UsdShade.MaterialBindingAPI.Apply(prim).Bind(material)
    return mesh


def _author_material(stage: Usd.Stage, looks_path: Sdf.Path, part: FacePart, card: bool = False) -> UsdShade.Material:
    """The part's UsdPreviewSurface; a card's opacity is read from its ``displayOpacity`` primvar."""
    from pxr import UsdShade

    material = UsdShade.Material.Define(stage, looks_path.AppendChild(f"{part.name}Look"))
    shader = UsdShade.Shader.Define(stage, material.GetPath().AppendChild("Surface"))
    shader.CreateIdAttr("UsdPreviewSurface")
    look = part.look
    shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*look.diffuse))
    shader.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(float(look.roughness))
    shader.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(0.0)
    opacity = shader.CreateInput("opacity", Sdf.ValueTypeNames.Float)
    if card:
        reader = UsdShade.Shader.Define(stage, material.GetPath().AppendChild("CardAlpha"))
        reader.CreateIdAttr("UsdPrimvarReader_float")
        reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set(CARD_ALPHA_PRIMVAR)
        reader.CreateInput("fallback", Sdf.ValueTypeNames.Float).Set(float(look.opacity))
        opacity.ConnectToSource(reader.ConnectableAPI(), "result", UsdShade.AttributeType.Output, Sdf.ValueTypeNames.Float)
    else:
        opacity.Set(float(look.opacity))
    if look.clearcoat:
        shader.CreateInput("clearcoat", Sdf.ValueTypeNames.Float).Set(float(look.clearcoat))
    material.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
    return material


@dataclass(frozen=True)
class _LocalTarget:
    name: str
    indices: np.ndarray  # local point indices
    offsets: np.ndarray  # dense over the mesh (n, 3)
    inbetweens: tuple[tuple[float, np.ndarray], ...]  # (weight, dense offsets)
    normal_offsets: np.ndarray | None = None  # dense (n, 3): the source's own, at weight 1


def _local_target(target: FaceTarget, piece: _MeshPiece, owner: np.ndarray, number: int) -> _LocalTarget | None:
    inside = owner[target.indices] == number
    if not inside.any():
        return None
    local = np.searchsorted(piece.part.vertices, target.indices[inside])
    count = piece.points.shape[0]

    def dense(offsets: np.ndarray) -> np.ndarray:
        full = np.zeros((count, 3))
        full[local] = offsets[inside]
        return full

    normals = dense(target.normal_offsets) if target.normal_offsets is not None else None
    return _LocalTarget(target.name, local, dense(target.offsets), tuple((b.weight, dense(b.offsets)) for b in target.inbetweens), normals)


def _empty_target(target: FaceTarget, count: int) -> _LocalTarget:
    """A target that moves nothing still gets a (one-point, zero) BlendShape so its channel exists."""
    return _LocalTarget(target.name, np.array([0]), np.zeros((count, 3)), ())


def _author_blend_shape(stage: Usd.Stage, mesh: UsdGeom.Mesh, piece: _MeshPiece, target: _LocalTarget) -> tuple[str, Sdf.Path]:
    shape = UsdSkel.BlendShape.Define(stage, mesh.GetPath().AppendChild(target.name))
    inbetweens = list(target.inbetweens)
    dense_shapes = [target.offsets, *(offsets for _, offsets in inbetweens)]
    changed = np.zeros(piece.points.shape[0], dtype=bool)
    changed[target.indices] = True
    normal_offsets: list[np.ndarray | None] = [None] * len(dense_shapes)
    if piece.computed_normals is not None:
        computed = [vertex_normals(piece.points + offsets, piece.triangles) - piece.computed_normals for offsets in dense_shapes]
        if target.normal_offsets is not None:
            computed[0] = target.normal_offsets  # the source's own, which match its rest normals
        elif not any(0.0 < weight < 1.0 for weight, _ in inbetweens):
            halfway = _normals_inbetween(piece, target.offsets, computed[0])
            if halfway is not None:
                inbetweens.append((NORMAL_INBETWEEN, target.offsets * NORMAL_INBETWEEN))
                dense_shapes.append(inbetweens[-1][1])
                computed.append(halfway)
        for values in computed:
            changed |= np.abs(values).max(axis=1) > NORMAL_TOLERANCE
        normal_offsets = list(computed)
    indices = np.flatnonzero(changed)
    shape.CreatePointIndicesAttr().Set(Vt.IntArray.FromNumpy(indices.astype(np.int32)))
    shape.CreateOffsetsAttr().Set(Vt.Vec3fArray.FromNumpy(dense_shapes[0][indices].astype(np.float32)))
    if normal_offsets[0] is not None:
        shape.CreateNormalOffsetsAttr().Set(Vt.Vec3fArray.FromNumpy(normal_offsets[0][indices].astype(np.float32)))
    for (weight, offsets), normals in zip(inbetweens, normal_offsets[1:]):
        inbetween = shape.CreateInbetween(_inbetween_name(weight))
        inbetween.SetWeight(float(weight))
        inbetween.SetOffsets(Vt.Vec3fArray.FromNumpy(offsets[indices].astype(np.float32)))
        if normals is not None:
            inbetween.SetNormalOffsets(Vt.Vec3fArray.FromNumpy(normals[indices].astype(np.float32)))
    return target.name, shape.GetPath()


def _normals_inbetween(piece: _MeshPiece, offsets: np.ndarray, full: np.ndarray) -> np.ndarray | None:
    """The normal offsets of a halfway inbetween, where blending the end shape's linearly is off by more than 1 degree.

    Normals do not blend linearly: such an inbetween (its points exactly
    halfway, so the points deform as before) keeps them close at partial
    weights. None where linear blending is close enough everywhere.
    """
    rest = piece.computed_normals
    halfway = vertex_normals(piece.points + offsets * NORMAL_INBETWEEN, piece.triangles)
    blended = rest + NORMAL_INBETWEEN * full
    blended /= np.maximum(np.linalg.norm(blended, axis=1, keepdims=True), 1e-12)
    if np.einsum("ij,ij->i", blended, halfway).min() >= np.cos(np.radians(NORMAL_INBETWEEN_ANGLE)):
        return None
    return halfway - rest


def _inbetween_name(weight: float) -> str:
    """A valid attribute name for an inbetween at ``weight`` (e.g. ``w0p5``, ``wm0p25``)."""
    text = f"{weight:g}".replace("-", "m").replace(".", "p")
    return f"w{text}"


def _author_labels(prim: Usd.Prim, model: FaceModel, piece: _MeshPiece) -> None:
    vertices = piece.part.vertices
    for name, index in model.landmarks.items():
        position = np.searchsorted(vertices, index)
        if position < vertices.size and vertices[position] == index:
            attribute = prim.CreateAttribute(LANDMARK_PREFIX + name, Sdf.ValueTypeNames.Int, custom=True, variability=Sdf.VariabilityUniform)
            attribute.Set(int(position))
    for name, region in model.regions.items():
        inside = region[np.isin(region, vertices)]
        if inside.size:
            attribute = prim.CreateAttribute(REGION_PREFIX + name, Sdf.ValueTypeNames.IntArray, custom=True, variability=Sdf.VariabilityUniform)
            attribute.Set(Vt.IntArray.FromNumpy(np.searchsorted(vertices, inside).astype(np.int32)))
