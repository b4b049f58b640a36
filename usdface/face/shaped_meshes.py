"""The meshes of a head file with their shapes, as a glTF or USD reader finds them.

Every reader gives :class:`ShapedMesh` values in usdface's face space
(centimetres, +Y up, the face looking along +Z), with each morph target or
BlendShape dense over the mesh's points under the name the file gives it.
:mod:`usdface.face.head_import` turns them into a face model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import FaceModelError
from .model import PartLook


@dataclass(frozen=True, eq=False)
class MeshShape:
    """One morph target or BlendShape: dense (n, 3) offsets at weight 1, normal offsets where the file has them."""

    name: str
    offsets: np.ndarray
    normal_offsets: np.ndarray | None = None
    inbetweens: tuple[tuple[float, np.ndarray], ...] = ()


@dataclass(frozen=True, eq=False)
class ShapedMesh:
    """One mesh of a head file: points, polygons, optional normals and UVs, its shapes.

    ``uvs`` are per point when ``uv_indices`` is None, else one index per face corner.
    ``look``: the colour, roughness and opacity of the file's material, where it has one.
    """

    name: str
    points: np.ndarray
    face_vertex_counts: np.ndarray
    face_vertex_indices: np.ndarray
    normals: np.ndarray | None
    uvs: np.ndarray | None
    uv_indices: np.ndarray | None
    shapes: tuple[MeshShape, ...]
    look: PartLook | None = None

    def __post_init__(self) -> None:
        count = self.points.shape[0]
        for shape in self.shapes:
            arrays = [shape.offsets, *(offsets for _, offsets in shape.inbetweens)]
            if shape.normal_offsets is not None:
                arrays.append(shape.normal_offsets)
            if any(array.shape != (count, 3) for array in arrays):
                raise FaceModelError(f"mesh {self.name}: shape {shape.name!r} does not have one offset per point ({count})")
            if not all(np.isfinite(array).all() for array in arrays):
                raise FaceModelError(f"mesh {self.name}: shape {shape.name!r} has offsets that are NaN or infinite")
        if not np.isfinite(self.points).all():
            raise FaceModelError(f"mesh {self.name}: points contain NaN or infinity")


def to_face_space(points: np.ndarray, meters_per_unit: float, up_axis: str) -> np.ndarray:
    """Points (or offsets) from a file's units and up axis to centimetres, +Y up.

    A Z-up file's front (-Y) becomes +Z.

    >>> to_face_space(np.array([[1.0, -2.0, 3.0]]), 0.01, "Z").tolist()
    [[1.0, 3.0, 2.0]]
    """
    scaled = np.asarray(points, dtype=np.float64) * (meters_per_unit * 100.0)
    if up_axis == "Z":
        return np.stack([scaled[..., 0], scaled[..., 2], -scaled[..., 1]], axis=-1)
    return scaled
