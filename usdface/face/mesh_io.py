"""Reading a head mesh of any topology: OBJ, glTF/GLB, USD (and PLY/STL through trimesh).

:func:`read_mesh` returns a :class:`HeadMesh`: points, polygons (quads kept
where the file has them), optional texture coordinates, and how many
centimetres one unit of the file is when the format says so (glTF is in
metres; a USD stage states ``metersPerUnit``; OBJ, PLY and STL do not say).
glTF scenes are flattened with their node transforms by trimesh; USD
stages by their world transforms (every ``Mesh`` prim, Y-up or Z-up as
authored).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ConfigurationError, InputFileError
from .obj import read_obj

#: File suffixes :func:`read_mesh` understands.
SUFFIXES: tuple[str, ...] = (".obj", ".gltf", ".glb", ".usd", ".usda", ".usdc", ".usdz", ".ply", ".stl")


@dataclass(frozen=True, eq=False)
class HeadMesh:
    """A mesh as read: polygons as counts + indices; ``cm_per_unit`` None when the file does not say."""

    points: np.ndarray
    face_vertex_counts: np.ndarray
    face_vertex_indices: np.ndarray
    uvs: np.ndarray | None = None
    uv_indices: np.ndarray | None = None
    cm_per_unit: float | None = None
    name: str = "head"


def read_mesh(path: str | os.PathLike[str]) -> HeadMesh:
    """Read a head mesh from ``path`` (the format from its suffix, see :data:`SUFFIXES`)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise InputFileError(f"{path}: unknown mesh format {suffix!r} (use one of {', '.join(SUFFIXES)})")
    if not path.is_file():
        raise InputFileError(f"no mesh file at {path}")
    if suffix == ".obj":
        mesh = read_obj(path)
        return HeadMesh(mesh.points, mesh.face_vertex_counts, mesh.face_vertex_indices, mesh.uvs, mesh.uv_indices, None, path.stem)
    if suffix.startswith(".usd"):
        return _read_usd(path)
    return _read_trimesh(path, cm_per_unit=100.0 if suffix in (".gltf", ".glb") else None)


def _read_trimesh(path: Path, cm_per_unit: float | None) -> HeadMesh:
    try:
        import trimesh
    except ImportError as exc:  # pragma: no cover - trimesh is a dependency
        raise ConfigurationError("reading glTF, PLY and STL heads needs trimesh") from exc
    if path.suffix.lower() in (".gltf", ".glb"):
        from .gltf_head import load_gltf

        load_gltf(path)  # a truncated or foreign file gets the glTF reader's clear error
    try:
        loaded = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # trimesh raises many kinds for a bad file
        raise InputFileError(f"cannot read {path}: {exc}") from exc
    if not isinstance(loaded, trimesh.Trimesh) or loaded.faces.size == 0:
        raise InputFileError(f"{path} holds no triangle mesh")
    faces = np.asarray(loaded.faces, dtype=np.int64)
    uvs = getattr(loaded.visual, "uv", None)
    uvs = np.asarray(uvs, dtype=np.float64) if uvs is not None and len(uvs) == len(loaded.vertices) else None
    counts = np.full(faces.shape[0], 3, dtype=np.int64)
    return HeadMesh(np.asarray(loaded.vertices, dtype=np.float64), counts, faces.reshape(-1), uvs, None, cm_per_unit, path.stem)


def _read_usd(path: Path) -> HeadMesh:
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(path))
    if stage is None:
        raise InputFileError(f"cannot open USD stage {path}")
    xforms = UsdGeom.XformCache(Usd.TimeCode.Default())
    points, counts, indices = [], [], []
    offset = 0
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        mesh = UsdGeom.Mesh(prim)
        local = mesh.GetPointsAttr().Get()
        if local is None or len(local) == 0:
            continue
        matrix = np.array(xforms.GetLocalToWorldTransform(prim), dtype=np.float64)
        points.append(np.asarray(local, dtype=np.float64) @ matrix[:3, :3] + matrix[3, :3])
        counts.append(np.asarray(mesh.GetFaceVertexCountsAttr().Get(), dtype=np.int64))
        indices.append(np.asarray(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64) + offset)
        offset += len(local)
    if not points:
        raise InputFileError(f"{path} holds no Mesh prim with points")
    all_points = np.concatenate(points)
    if UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z:
        all_points = all_points[:, [0, 2, 1]] * np.array([1.0, 1.0, -1.0])  # Z-up to Y-up
    return HeadMesh(all_points, np.concatenate(counts), np.concatenate(indices), None, None,
                    100.0 * UsdGeom.GetStageMetersPerUnit(stage), path.stem)
