"""A vectorised Wavefront OBJ reader for face meshes (positions, polygons, UVs, material groups).

Lines are classified once and each kind is parsed in one numpy call, so
the 26,719-vertex ICT-FaceKit head reads in a few hundredths of a second.
Supported: ``v``, ``vt``, ``f`` (``v``, ``v/vt``, ``v//vn``, ``v/vt/vn``;
negative indices count back from the vertices read so far in the file,
which is exact when all vertices come before the faces), ``usemtl``.
Normals, groups, lines and free-form statements are ignored.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputFileError


@dataclass(frozen=True, eq=False)
class ObjMesh:
    """What :func:`read_obj` found: 0-based indices, UVs per face corner when the file has them."""

    points: np.ndarray
    face_vertex_counts: np.ndarray
    face_vertex_indices: np.ndarray
    uvs: np.ndarray | None
    uv_indices: np.ndarray | None
    material_groups: tuple[tuple[str, int, int], ...]  # (material, first face, face after the last)


def _read(path: str | os.PathLike[str]) -> bytes:
    try:
        return Path(path).read_bytes()
    except OSError as exc:
        raise InputFileError(f"cannot read OBJ file {path}: {exc.strerror}") from exc


def _numbers(bodies: list[bytes], per_line: int, path: object, what: str, dtype: type = float) -> np.ndarray:
    if not bodies:
        return np.zeros((0, per_line), dtype=dtype)
    values = np.array(b" ".join(bodies).split(), dtype=dtype) if dtype is int else np.fromstring(b" ".join(bodies), dtype=dtype, sep=" ")
    if values.size != len(bodies) * per_line:
        raise InputFileError(f"{path}: {what} lines do not all have {per_line} numbers")
    return values.reshape(len(bodies), per_line)


def read_obj(path: str | os.PathLike[str]) -> ObjMesh:
    """Read positions, polygons, UVs and material groups of an OBJ file."""
    data = _read(path)
    vertices, uvs, faces = [], [], []
    groups: list[tuple[str, int]] = []
    for line in data.splitlines():
        head = line[:2]
        if head == b"v ":
            vertices.append(line[2:])
        elif head == b"vt":
            uvs.append(line[3:])
        elif head == b"f ":
            faces.append(line[2:])
        elif line.startswith(b"usemtl"):
            groups.append((line[6:].strip().decode("utf-8", "replace"), len(faces)))
    if not vertices or not faces:
        raise InputFileError(f"{path} has no vertices or no faces")
    width = len(vertices[0].split())
    points = _numbers(vertices, width, path, "v")[:, :3]
    uv_values = _numbers(uvs, len(uvs[0].split()), path, "vt")[:, :2] if uvs else None
    counts = np.fromiter((len(body.split()) for body in faces), dtype=np.int64, count=len(faces))
    first = faces[0].split()[0]
    if b"//" in first:
        slots, text = 2, b" ".join(faces).replace(b"//", b" ")
    else:
        slots, text = first.count(b"/") + 1, b" ".join(faces).replace(b"/", b" ")
    try:
        corners = np.array(text.split(), dtype=np.int64)
    except ValueError as exc:
        raise InputFileError(f"{path}: a face line holds something that is not an index") from exc
    if corners.size != int(counts.sum()) * slots:
        raise InputFileError(f"{path}: face lines mix corner formats (expected {slots} indices per corner)")
    corners = corners.reshape(-1, slots)
    indices = _zero_based(corners[:, 0], points.shape[0], path, "vertex")
    uv_indices = None
    if uv_values is not None and slots >= 2 and b"//" not in first:
        uv_indices = _zero_based(corners[:, 1], uv_values.shape[0], path, "uv")
    material_groups = tuple(
        (name, start, groups[number + 1][1] if number + 1 < len(groups) else len(faces))
        for number, (name, start) in enumerate(groups)
        if (groups[number + 1][1] if number + 1 < len(groups) else len(faces)) > start
    )
    return ObjMesh(points, counts, indices, uv_values if uv_indices is not None else None, uv_indices, material_groups)


def _zero_based(indices: np.ndarray, count: int, path: object, what: str) -> np.ndarray:
    indices = np.where(indices < 0, count + indices, indices - 1)
    if indices.size and (indices.min() < 0 or indices.max() >= count):
        raise InputFileError(f"{path}: a face refers to a {what} index outside the {count} defined")
    return indices


def read_obj_points(path: str | os.PathLike[str], expected: int | None = None) -> np.ndarray:
    """Only the vertex positions of an OBJ file, (n, 3); ``expected`` checks the count."""
    data = _read(path)
    start = 0 if data.startswith(b"v ") else data.find(b"\nv ") + 1
    if start == 0 and not data.startswith(b"v "):
        raise InputFileError(f"{path} has no vertices")
    end = _block_end(data, start)
    if data.find(b"\nv ", end - 1) >= 0:
        # vertices are not one contiguous block: classify every line
        bodies = [line[2:] for line in data.splitlines() if line[:2] == b"v "]
    else:
        bodies = data[start:end].replace(b"v ", b" ").splitlines()
    width = len(bodies[0].split())
    points = _numbers(bodies, width, path, "v")[:, :3]
    if expected is not None and points.shape[0] != expected:
        raise InputFileError(f"{path} has {points.shape[0]} vertices, expected {expected}")
    return points


def _block_end(data: bytes, start: int) -> int:
    """End of the run of consecutive ``v`` lines beginning at ``start``."""
    position = start
    while True:
        newline = data.find(b"\n", position)
        if newline < 0:
            return len(data)
        if data[newline + 1 : newline + 3] != b"v ":
            return newline + 1
        position = newline + 1


def face_section(path: str | os.PathLike[str]) -> bytes:
    """The bytes from the first face or material line on: equal for OBJs of identical topology."""
    data = _read(path)
    positions = [p for p in (data.find(b"\nf "), data.find(b"\nusemtl")) if p >= 0]
    return data[min(positions):] if positions else b""
