"""USD helpers: atomic layer saves, fast time samples, blend-shape checks."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, UsdSkel, Vt

from usdface.errors import StageError
from usdface.usd.layers import open_stage, save_layer
from usdface.usd.timesamples import write_float_array_samples
from usdface.usd.validation import blend_shape_issues, validate_stage


def test_time_samples_read_back_exactly_from_usdc(tmp_path):
    path = tmp_path / "anim.usdc"
    layer = Sdf.Layer.CreateNew(str(path))
    weights = np.random.default_rng(1).random((50, 7), dtype=np.float32)
    written = write_float_array_samples(layer, "/Anim.blendShapeWeights", np.arange(50) + 1.0, weights)
    save_layer(layer)
    assert written == 50
    reopened = Sdf.Layer.FindOrOpen(str(path))
    attribute = Sdf.Path("/Anim.blendShapeWeights")
    assert reopened.ListTimeSamplesForPath(attribute) == [float(t) for t in range(1, 51)]
    np.testing.assert_array_equal(np.asarray(reopened.QueryTimeSample(attribute, 10.0)), weights[9])


def test_rewriting_samples_replaces_the_old_curve():
    layer = Sdf.Layer.CreateAnonymous(".usdc")
    write_float_array_samples(layer, "/A.w", [0.0, 1.0, 2.0], np.zeros((3, 2)))
    write_float_array_samples(layer, "/A.w", [5.0], np.ones((1, 2)))
    assert layer.ListTimeSamplesForPath("/A.w") == [5.0]


def test_mismatched_rows_and_times_are_rejected():
    with pytest.raises(ValueError, match="one row per time"):
        write_float_array_samples(Sdf.Layer.CreateAnonymous(), "/A.w", [0.0], np.zeros((2, 3)))


def test_save_layer_writes_atomically_and_keeps_the_layer_usable(tmp_path):
    path = tmp_path / "shot.usda"
    layer = Sdf.Layer.CreateNew(str(path))
    Sdf.CreatePrimInLayer(layer, "/Shot")
    save_layer(layer)
    assert "Shot" in path.read_text()
    Sdf.CreatePrimInLayer(layer, "/Other")
    save_layer(layer)
    assert layer.GetPrimAtPath("/Other") and "Other" in path.read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["shot.usda"]


def test_open_stage_errors_are_typed(tmp_path):
    with pytest.raises(StageError, match="no USD file"):
        open_stage(tmp_path / "missing.usda")
    broken = tmp_path / "broken.usda"
    broken.write_text("#usda 1.0\ndef Xform \"A\" {\n")
    with pytest.raises(StageError, match="cannot open"):
        open_stage(broken)


def _mesh_with_shape(offsets: int, indices: list[int] | None) -> Usd.Stage:
    stage = Usd.Stage.CreateInMemory()
    UsdSkel.Root.Define(stage, "/Face")
    mesh = UsdGeom.Mesh.Define(stage, "/Face/Head")
    mesh.CreatePointsAttr(Vt.Vec3fArray([(0, 0, 0), (1, 0, 0), (0, 1, 0)]))
    mesh.CreateFaceVertexCountsAttr([3])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2])
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    shape = UsdSkel.BlendShape.Define(stage, "/Face/Head/open")
    shape.CreateOffsetsAttr(Vt.Vec3fArray([(0, 0.1, 0)] * offsets))
    if indices is not None:
        shape.CreatePointIndicesAttr(Vt.IntArray(indices))
    binding.CreateBlendShapesAttr(["open"])
    binding.CreateBlendShapeTargetsRel().SetTargets([shape.GetPath()])
    return stage


def test_blend_shape_checks_catch_what_usd_validation_does_not():
    assert blend_shape_issues(_mesh_with_shape(2, [0, 2])) == []
    assert blend_shape_issues(_mesh_with_shape(3, None)) == []
    length = blend_shape_issues(_mesh_with_shape(3, [0, 2]))
    assert [i.check for i in length] == ["usdface:BlendShapeOffsets"] and "expected 2" in length[0].message
    out_of_range = blend_shape_issues(_mesh_with_shape(2, [0, 9]))
    assert "outside the mesh's 3 points" in out_of_range[0].message
    dense_mismatch = validate_stage(_mesh_with_shape(2, None))
    assert any("expected 3" in issue.message for issue in dense_mismatch)
