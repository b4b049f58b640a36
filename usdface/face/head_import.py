"""A head that brings its own shapes, as a face model: ``usdface face import``.

The head's meshes are read from glTF/GLB (:mod:`usdface.face.gltf_head`)
or USD (:mod:`usdface.face.usd_head`); every mesh becomes a part, its kind
(skin, eyes, teeth, tongue, ...) taken from its name by
``data/head_import.toml``. Vertices a file splits only for its UVs (same
point, normal and shape offsets) are joined again, their UVs kept per face
corner, so each part is one connected surface. Shape names are recognised by
:mod:`usdface.face.shape_names`; a shape of the same name on several meshes
(``jawOpen`` on the head and the lower teeth) is one target moving all of
them. The result is an ordinary face model: ARKit shapes drive visemes
through the recipes, a registered set's viseme shapes are driven directly.

What was recognised and what was left out travels in the model's metadata
(``shapes``, ``ignoredShapes``, ``visemeSet``) into the asset's layer data,
where ``usdface face info`` shows it.
"""

from __future__ import annotations

import functools
import json
import logging
import os
import tomllib
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path

import numpy as np

from ..errors import FaceModelError, InputFileError
from ..visemes.names import PART_KINDS
from ..visemes.recipes import resolve_recipe, viseme_recipes
from .model import FaceModel, FacePart, FaceTarget, Inbetween, PartLook, triangulate, vertex_normals
from .shape_names import ARKIT, EXPRESSION, OTHER, VISEME, Recognition, identifier, name_words, recognise
from .shaped_meshes import MeshShape, ShapedMesh

log = logging.getLogger(__name__)

GLTF_SUFFIXES = (".glb", ".gltf")
USD_SUFFIXES = (".usd", ".usda", ".usdc", ".usdz")
#: Offsets below this (centimetres) are no motion: a file's rounding, not a shape.
MOTION_TOLERANCE = 1e-7


@functools.cache
def import_rules() -> dict:
    """The part-kind words and looks (for meshes without a material) of ``data/head_import.toml``."""
    return tomllib.loads((resources.files("usdface.face") / "data" / "head_import.toml").read_text(encoding="utf-8"))


def read_shaped_meshes(path: str | os.PathLike[str]) -> tuple[tuple[ShapedMesh, ...], dict[str, str]]:
    """The meshes of a glTF or USD head, and the part kinds the file itself states."""
    path = Path(path)
    if not path.is_file():
        raise InputFileError(f"no head file at {path}")
    suffix = path.suffix.lower()
    try:
        if suffix in GLTF_SUFFIXES:
            from .gltf_head import read_gltf_head

            return read_gltf_head(path)
        if suffix in USD_SUFFIXES:
            from .usd_head import read_usd_head

            return read_usd_head(path)
    except FaceModelError as exc:
        if str(path) in str(exc):
            raise
        raise FaceModelError(f"{path}: {exc}") from exc
    raise InputFileError(f"{path}: face import reads glTF ({', '.join(GLTF_SUFFIXES)}) and USD ({', '.join(USD_SUFFIXES)}) heads")


def import_head(path: str | os.PathLike[str], names: Mapping[str, str] | None = None) -> FaceModel:
    """The face model of a glTF or USD head with its own shapes; ``names`` override the recognised names."""
    path = Path(path)
    meshes, stated_kinds = read_shaped_meshes(path)
    sources = [shape.name for mesh in meshes for shape in mesh.shapes]
    recognition = recognise(sources, names)
    _check_speaks(path, recognition, sources)
    welded = [mesh for mesh in map(weld, meshes) if mesh.face_vertex_counts.size]  # a mesh without faces shows nothing
    if not welded:
        raise FaceModelError(f"{path}: none of its meshes has a face")
    kinds = part_kinds([mesh.name for mesh in welded], [len(mesh.shapes) for mesh in welded], stated_kinds)
    return _model(path, welded, kinds, recognition)


def _check_speaks(path: Path, recognition: Recognition, sources: Sequence[str]) -> None:
    """Refuse a head none of whose shapes speech can drive."""
    if recognition.viseme_set is not None:
        return
    arkit = [shape.name for shape in recognition.shapes if shape.kind == ARKIT]
    if any(resolve_recipe(recipe, arkit) for recipe in viseme_recipes().values()):
        return
    unique = list(dict.fromkeys(sources))
    listed = ", ".join(unique[:12]) + (" ..." if len(unique) > 12 else "") if unique else "none"
    closest = min(recognition.partial_sets.items(), key=lambda item: len(item[1]), default=None)
    partial = f"{closest[0]} lacks {' '.join(closest[1])}" if closest else ""
    raise FaceModelError(
        f"{path}: no shape speech can drive: none is an ARKit mouth or jaw shape, and no viseme set is complete"
        f"{f' ({partial})' if partial else ''}. Its shapes: {listed}. Name them with --names SOURCE=ARKIT_NAME or "
        f"SOURCE=SET:VISEME, or give the head usdface's shapes with 'usdface face adapt'."
    )


def weld(mesh: ShapedMesh) -> ShapedMesh:
    """``mesh`` with the vertices it splits only for UVs joined (same point, normal and shape offsets), UVs per corner.

    Faces that repeat a vertex (after joining, or in the file) are left out.
    """
    merged = _first_copies(mesh)
    order = np.unique(merged)  # the vertices kept, in the file's order
    remap = np.searchsorted(order, merged)
    counts, indices, corners = _without_degenerate(mesh.face_vertex_counts, remap[mesh.face_vertex_indices])
    if order.size == mesh.points.shape[0] and corners.size == mesh.face_vertex_indices.size:
        return mesh
    uvs, uv_indices = mesh.uvs, mesh.uv_indices
    if uvs is not None:
        corner_uvs = (uv_indices if uv_indices is not None else mesh.face_vertex_indices)[corners]
        used, uv_indices = np.unique(corner_uvs, return_inverse=True)
        uvs, uv_indices = uvs[used], uv_indices.reshape(-1)
    shapes = tuple(
        MeshShape(
            shape.name,
            shape.offsets[order],
            None if shape.normal_offsets is None else shape.normal_offsets[order],
            tuple((weight, offsets[order]) for weight, offsets in shape.inbetweens),
        )
        for shape in mesh.shapes
    )
    normals = None if mesh.normals is None else mesh.normals[order]
    return ShapedMesh(mesh.name, mesh.points[order], counts, indices, normals, uvs, uv_indices, shapes, mesh.look)


def _first_copies(mesh: ShapedMesh) -> np.ndarray:
    """For each vertex, the first vertex with the same point, normal and shape offsets (itself when it is the first).

    Only vertices that share their point with another are compared in full.
    """
    _, group, sizes = np.unique(mesh.points, axis=0, return_inverse=True, return_counts=True)
    group = group.reshape(-1)
    shared = np.flatnonzero(sizes[group] > 1)
    first = np.arange(mesh.points.shape[0])
    if shared.size == 0:
        return first
    columns = [group[shared, None].astype(np.float64)]
    if mesh.normals is not None:
        columns.append(mesh.normals[shared])
    for shape in mesh.shapes:
        columns.append(shape.offsets[shared])
        columns.extend(offsets[shared] for _, offsets in shape.inbetweens)
        if shape.normal_offsets is not None:
            columns.append(shape.normal_offsets[shared])
    _, earliest, inverse = np.unique(np.concatenate(columns, axis=1), axis=0, return_index=True, return_inverse=True)
    first[shared] = shared[earliest[inverse.reshape(-1)]]
    return first


def _without_degenerate(counts: np.ndarray, indices: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Faces that repeat no vertex: (counts, indices, the kept corners' positions in the input)."""
    starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
    face_of_corner = np.repeat(np.arange(counts.size), counts)
    following = np.arange(indices.size) + 1
    following[starts + counts - 1] = starts
    bad = np.zeros(counts.size, dtype=bool)
    bad[face_of_corner[indices == indices[following]]] = True
    corners = np.flatnonzero(~bad[face_of_corner])
    return counts[~bad], indices[corners], corners


def part_kinds(names: Sequence[str], shape_counts: Sequence[int], stated: Mapping[str, str] | None = None) -> list[str]:
    """Each mesh's part kind: as the file states it, else by the words of its name, else skin for the mesh with most shapes.

    >>> part_kinds(["Wolf3D_Head", "Wolf3D_Teeth", "EyeLeft", "Wolf3D_Hair", "Mesh"], [52, 4, 0, 0, 0])
    ['skin', 'teeth', 'eyes', 'other', 'other']
    >>> part_kinds(["Mesh_0", "Mesh_1"], [0, 3])
    ['other', 'skin']
    """
    stated = dict(stated or {})
    kinds: list[str | None] = []
    for name in names:
        if stated.get(name) in PART_KINDS:
            kinds.append(stated[name])
            continue
        words = set(name_words(name)) | {name.lower()}
        kinds.append(next((rule["kind"] for rule in import_rules()["part_kinds"] if words & set(rule["words"])), None))
    if "skin" not in kinds and None in kinds:
        unnamed = [number for number, kind in enumerate(kinds) if kind is None]
        kinds[max(unnamed, key=lambda number: shape_counts[number])] = "skin"
    return [kind or "other" for kind in kinds]


def _model(path: Path, meshes: list[ShapedMesh], kinds: list[str], recognition: Recognition) -> FaceModel:
    """The face model of welded meshes: one part each, one target per kept shape name."""
    looks = import_rules()["looks"]
    starts = np.concatenate(([0], np.cumsum([mesh.points.shape[0] for mesh in meshes]))).astype(np.int64)
    parts, taken = [], set()
    for number, (mesh, kind) in enumerate(zip(meshes, kinds)):
        name = identifier(mesh.name)
        while name in taken:
            name = f"{name}_{number}"
        taken.add(name)
        look = mesh.look or _kind_look(looks.get(kind, looks["other"]))
        parts.append(FacePart(name, kind, np.arange(starts[number], starts[number + 1]), look))
    points = np.concatenate([mesh.points for mesh in meshes])
    counts = np.concatenate([mesh.face_vertex_counts for mesh in meshes])
    indices = np.concatenate([mesh.face_vertex_indices + start for mesh, start in zip(meshes, starts)])
    normals = None
    if any(mesh.normals is not None for mesh in meshes):
        normals = np.concatenate([
            mesh.normals if mesh.normals is not None else vertex_normals(mesh.points, triangulate(mesh.face_vertex_counts, mesh.face_vertex_indices))
            for mesh in meshes
        ])
    uvs, uv_indices = _uvs(meshes)
    targets = [_target(shape.name, shape.source, meshes, starts) for shape in recognition.shapes]
    metadata = {
        "source": f"{path.name} (face import)",
        "shapes": json.dumps({shape.name: shape.source for shape in recognition.shapes if shape.name != shape.source}),
        "recognisedShapes": json.dumps({kind: [s.name for s in recognition.shapes if s.kind == kind] for kind in (ARKIT, VISEME, EXPRESSION)}),
        "ignoredShapes": json.dumps([list(item) for item in recognition.ignored]),
        "visemeSet": recognition.viseme_set or "",
    }
    log.info("imported %s: %d parts, %d shapes (%d recognised)", path, len(parts), len(targets), sum(s.kind != OTHER for s in recognition.shapes))
    return FaceModel(
        identifier(path.stem), points, counts, indices, parts=tuple(parts), targets=tuple(targets),
        uvs=uvs, uv_indices=uv_indices, normals=normals, metadata=metadata,
    )


def _kind_look(table: Mapping[str, object]) -> PartLook:
    """A part kind's look from ``data/head_import.toml``, for meshes the file gives no material."""
    diffuse, roughness = table["diffuse"], table["roughness"]
    numbers = (int, float)
    if not (isinstance(diffuse, list) and len(diffuse) == 3 and all(isinstance(v, numbers) for v in diffuse)
            and isinstance(roughness, numbers)):
        raise FaceModelError(f"data/head_import.toml: a look needs diffuse = [red, green, blue] and a number roughness, not {dict(table)!r}")
    red, green, blue = (float(v) for v in diffuse)
    return PartLook((red, green, blue), float(roughness))


def _uvs(meshes: list[ShapedMesh]) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Face-varying UVs of all meshes (a mesh without UVs gets (0, 0) corners), or None when no mesh has any."""
    if all(mesh.uvs is None for mesh in meshes):
        return None, None
    values, corner_indices, offset = [], [], 0
    for mesh in meshes:
        if mesh.uvs is None:
            uvs, per_corner = np.zeros((1, 2)), np.zeros(mesh.face_vertex_indices.size, dtype=np.int64)
        else:
            uvs = mesh.uvs
            per_corner = mesh.uv_indices if mesh.uv_indices is not None else mesh.face_vertex_indices
        values.append(uvs)
        corner_indices.append(per_corner + offset)
        offset += uvs.shape[0]
    uvs = np.concatenate(values)
    unique, inverse = np.unique(uvs, axis=0, return_inverse=True)
    return unique, inverse.reshape(-1)[np.concatenate(corner_indices)]


def _target(name: str, source: str, meshes: list[ShapedMesh], starts: np.ndarray) -> FaceTarget:
    """One target from the shapes called ``source`` on every mesh (global vertex indices)."""
    indices: list[np.ndarray] = []
    offsets: list[np.ndarray] = []
    normals: list[np.ndarray] = []
    inbetween_offsets: dict[float, list[np.ndarray]] = {}
    with_normals = True
    weights = sorted({weight for mesh in meshes for shape in mesh.shapes if shape.name == source for weight, _ in shape.inbetweens})
    for mesh, start in zip(meshes, starts):
        shape = next((item for item in mesh.shapes if item.name == source), None)
        if shape is None:
            continue
        moving = [shape.offsets, *(o for _, o in shape.inbetweens)]
        if shape.normal_offsets is not None:
            moving.append(shape.normal_offsets)
        moved = np.flatnonzero(np.max([np.abs(array).max(axis=1) for array in moving], axis=0) > MOTION_TOLERANCE)
        indices.append(moved + start)
        offsets.append(shape.offsets[moved])
        with_normals &= shape.normal_offsets is not None
        normals.append(shape.normal_offsets[moved] if shape.normal_offsets is not None else np.zeros((moved.size, 3)))
        at = dict(shape.inbetweens)
        for weight in weights:
            # A mesh without this inbetween follows its end shape linearly there.
            inbetween_offsets.setdefault(weight, []).append(at[weight][moved] if weight in at else shape.offsets[moved] * weight)
    all_indices = np.concatenate(indices) if indices else np.zeros(0, dtype=np.int64)
    stacked = np.concatenate(offsets) if offsets else np.zeros((0, 3))
    inbetweens = tuple(Inbetween(weight, np.concatenate(parts)) for weight, parts in inbetween_offsets.items())
    normal_offsets = np.concatenate(normals) if with_normals and normals else None
    return FaceTarget(name, all_indices, stacked, inbetweens, normal_offsets)
