"""Authored normals: rest normals on every mesh, and BlendShape normalOffsets that follow the deformation.

The deformed normals are evaluated the way UsdSkel does it (its own
sub-shape weights, so inbetweens count; the authored normalOffsets added to
the rest normals), read from the asset reopened from disk, and compared
with normals recomputed from the deformed mesh.
"""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Usd, UsdGeom, UsdSkel, Vt

from usdface.face import builtin_face, import_ict, write_face_asset
from usdface.face.model import triangulate, vertex_normals
from usdface.testing import assert_stage_valid

MAX_ANGLE = 2.0  # degrees
SHARE = 0.99


def _deformed(stage: Usd.Stage, weights: dict[str, float]) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """{mesh path: (deformed points, normals through normalOffsets, rest normals)} at ``weights``."""
    result = {}
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        mesh = UsdGeom.Mesh(prim)
        points = np.asarray(mesh.GetPointsAttr().Get(), dtype=np.float64)
        rest_normals = np.asarray(mesh.GetNormalsAttr().Get(), dtype=np.float64)
        binding = UsdSkel.BindingAPI(prim)
        query = UsdSkel.BlendShapeQuery(binding)
        names = list(binding.GetBlendShapesAttr().Get() or [])
        sub_weights, shape_indices, sub_indices = query.ComputeSubShapeWeights(Vt.FloatArray([weights.get(name, 0.0) for name in names]))
        moved, normals = points.copy(), rest_normals.copy()
        for weight, shape_index, sub_index in zip(sub_weights, shape_indices, sub_indices):
            if weight == 0.0:
                continue
            shape = query.GetBlendShape(int(shape_index))
            inbetween = query.GetInbetween(int(sub_index))
            offsets = inbetween.GetOffsets() if inbetween else shape.GetOffsetsAttr().Get()
            normal_offsets = inbetween.GetNormalOffsets() if inbetween else shape.GetNormalOffsetsAttr().Get()
            indices = np.asarray(shape.GetPointIndicesAttr().Get())
            moved[indices] += weight * np.asarray(offsets)
            normals[indices] += weight * np.asarray(normal_offsets)
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        result[str(prim.GetPath())] = (moved, normals, rest_normals)
    return result


def _angles(stage: Usd.Stage, path: str, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath(path))
    triangles = triangulate(np.asarray(mesh.GetFaceVertexCountsAttr().Get()), np.asarray(mesh.GetFaceVertexIndicesAttr().Get()))
    recomputed = vertex_normals(points, triangles)
    return np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", normals, recomputed), -1.0, 1.0)))


def _check_frame(path, weights: dict[str, float]) -> None:
    stage = assert_stage_valid(path)
    within, total, stale = 0, 0, 0
    for mesh_path, (points, normals, rest_normals) in _deformed(stage, weights).items():
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath(mesh_path))
        assert mesh.GetSubdivisionSchemeAttr().Get() == UsdGeom.Tokens.none and len(rest_normals) == len(points)
        assert np.allclose(np.linalg.norm(rest_normals, axis=1), 1.0, atol=1e-4), f"{mesh_path}: rest normals are not unit length"
        angles = _angles(stage, mesh_path, points, normals)
        within += int((angles <= MAX_ANGLE).sum())
        total += angles.size
        stale += int((_angles(stage, mesh_path, points, rest_normals) > MAX_ANGLE).sum())
    assert within >= SHARE * total, f"only {within} of {total} normals within {MAX_ANGLE} degrees"
    # Without the normalOffsets the rest normals would be far off: the check above has teeth.
    assert stale > 20 * (total - within) and stale > 100


@pytest.fixture(scope="module")
def builtin_asset(tmp_path_factory):
    return write_face_asset(builtin_face(1), tmp_path_factory.mktemp("normals") / "builtin.usdc")


@pytest.mark.parametrize("weight", [1.0, 0.85, 0.6, 0.3])
def test_builtin_normals_follow_the_aa_viseme(builtin_asset, weight):
    _check_frame(builtin_asset, {"AA": weight})


def test_builtin_normals_at_a_spoken_aa_frame(builtin_asset):
    """The weights of an AA frame of a spoken shot ("Bob saw a big apple."): AA blending out of MBP."""
    _check_frame(builtin_asset, {"AA": 0.71, "MBP": 0.28})


def test_builtin_normals_follow_a_half_blink_with_its_inbetween(builtin_asset):
    _check_frame(builtin_asset, {"blink": 0.5, "AA": 0.8})


@pytest.mark.slow
def test_ict_normals_follow_the_aa_viseme(ict_dir, tmp_path):
    asset = write_face_asset(import_ict(ict_dir, visemes="blendshapes"), tmp_path / "ict.usdc")
    _check_frame(asset, {"AA": 1.0})


def test_every_blend_shape_and_inbetween_carries_normal_offsets(builtin_asset):
    stage = Usd.Stage.Open(str(builtin_asset))
    shapes = [UsdSkel.BlendShape(prim) for prim in stage.Traverse() if prim.IsA(UsdSkel.BlendShape)]
    assert len(shapes) > 50 and any(shape.GetInbetweens() for shape in shapes)
    for shape in shapes:
        count = len(shape.GetOffsetsAttr().Get())
        assert len(shape.GetNormalOffsetsAttr().Get() or []) == count, shape.GetPath()
        for inbetween in shape.GetInbetweens():
            assert len(inbetween.GetNormalOffsets() or []) == count, f"{shape.GetPath()} {inbetween.GetAttr().GetName()}"
