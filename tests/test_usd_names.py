"""usdface.usd.names spells the UsdGeom, UsdSkel and UsdMedia names and answers their queries as those modules do."""

from __future__ import annotations

import pytest
from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdMedia, UsdSkel, Vt

from usdface.usd import names


def test_the_names_are_the_modules_tokens_and_types():
    assert (names.UP_AXIS, names.METERS_PER_UNIT, names.POINTS) == (UsdGeom.Tokens.upAxis, UsdGeom.Tokens.metersPerUnit, UsdGeom.Tokens.points)
    assert (names.SKEL_ANIMATION_SOURCE, names.SKEL_BLEND_SHAPES, names.SKEL_BLEND_SHAPE_TARGETS) == (
        UsdSkel.Tokens.skelAnimationSource, UsdSkel.Tokens.skelBlendShapes, UsdSkel.Tokens.skelBlendShapeTargets)
    assert (names.POINT_INDICES, names.OFFSETS, names.INBETWEENS) == (UsdSkel.Tokens.pointIndices, UsdSkel.Tokens.offsets, "inbetweens:")
    assert (names.FILE_PATH, names.AURAL_MODE, names.NON_SPATIAL, names.START_TIME, names.END_TIME) == (
        UsdMedia.Tokens.filePath, UsdMedia.Tokens.auralMode, UsdMedia.Tokens.nonSpatial, UsdMedia.Tokens.startTime, UsdMedia.Tokens.endTime)
    for name, schema in ((names.MESH, UsdGeom.Mesh), (names.SKEL_ROOT, UsdSkel.Root), (names.SKELETON, UsdSkel.Skeleton),
                         (names.BLEND_SHAPE, UsdSkel.BlendShape), (names.BINDING_API, UsdSkel.BindingAPI)):
        assert names.schema_type(name) == Tf.Type.Find(schema)


@pytest.mark.parametrize(("up_axis", "meters_per_unit"), [(None, None), ("Z", 1.0), ("Y", 0.0254)])
def test_the_stage_units_are_usd_geoms(up_axis, meters_per_unit):
    stage = Usd.Stage.CreateInMemory()
    if up_axis is not None:
        UsdGeom.SetStageUpAxis(stage, up_axis)
        UsdGeom.SetStageMetersPerUnit(stage, meters_per_unit)
    assert names.stage_up_axis(stage) == UsdGeom.GetStageUpAxis(stage)
    assert names.stage_meters_per_unit(stage) == UsdGeom.GetStageMetersPerUnit(stage)


def test_inbetween_offsets_are_usd_skels():
    stage = Usd.Stage.CreateInMemory()
    shape = stage.DefinePrim("/Shape", "BlendShape")
    vectors = Vt.Vec3fArray([Gf.Vec3f(1, 2, 3), Gf.Vec3f(4, 5, 6)])
    shape.CreateAttribute("inbetweens:unset", Sdf.ValueTypeNames.Point3fArray)
    shape.CreateAttribute("inbetweens:points", Sdf.ValueTypeNames.Point3fArray).Set(vectors)
    shape.CreateAttribute("inbetweens:vectors", Sdf.ValueTypeNames.Vector3fArray).Set(vectors)
    shape.CreateAttribute("inbetweens:vectors:normalOffsets", Sdf.ValueTypeNames.Vector3fArray).Set(vectors)
    shape.CreateAttribute("inbetweens:floats", Sdf.ValueTypeNames.FloatArray).Set(Vt.FloatArray([1, 2, 3]))
    shape.CreateAttribute("inbetweens:doubles", Sdf.ValueTypeNames.Point3dArray).Set(Vt.Vec3dArray([Gf.Vec3d(1, 2, 3)]))
    shape.CreateAttribute("inbetweens:one", Sdf.ValueTypeNames.Float3).Set(Gf.Vec3f(1, 2, 3))
    shape.CreateRelationship("inbetweens:relationship")
    shape.CreateAttribute("offsets", Sdf.ValueTypeNames.Vector3fArray).Set(vectors)
    expected = [inbetween.GetOffsets() for inbetween in UsdSkel.BlendShape(shape).GetInbetweens()]
    assert names.inbetween_offsets(shape) == expected
    assert len(expected) == 6 and [len(offsets) for offsets in expected].count(2) == 2


def test_a_blend_shape_is_what_usd_skel_takes_for_one():
    stage = Usd.Stage.CreateInMemory()
    stage.DefinePrim("/Shape", "BlendShape")
    stage.DefinePrim("/Mesh", "Mesh")
    stage.DefinePrim("/Untyped")
    blend_shape = names.schema_type(names.BLEND_SHAPE)
    for path in ("/Shape", "/Mesh", "/Untyped", "/Missing"):
        prim = stage.GetPrimAtPath(path)
        assert bool(prim and prim.IsA(blend_shape)) == bool(UsdSkel.BlendShape(prim)), path
