"""Face assets on disk: layout, validation, multi-part targets, and the evaluator against UsdSkel.BakeSkinning."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, UsdShade, UsdSkel, Vt

from usdface.errors import FaceModelError, StageError
from usdface.face import FaceEvaluator, FaceProbe, write_face_asset
from usdface.face.model import FaceTarget, Inbetween
from usdface.face.reference import bake_reference
from usdface.testing import assert_stage_valid

from .test_face_model import grid_model


@pytest.fixture(scope="module")
def model():
    rng = np.random.default_rng(11)
    jaw = FaceTarget("jawOpen", np.arange(10, 40), rng.normal(scale=0.3, size=(30, 3)),
                     (Inbetween(0.5, rng.normal(scale=0.3, size=(30, 3))), Inbetween(-0.4, rng.normal(scale=0.3, size=(30, 3)))))
    blink = FaceTarget("blink", np.arange(0, 6), rng.normal(scale=0.3, size=(6, 3)))
    still = FaceTarget("nothing", np.zeros(0, dtype=int), np.zeros((0, 3)))
    base = grid_model(targets=(jaw, blink, still))
    return base.with_changes(regions={"upperTeeth": np.arange(25, 30)})


@pytest.fixture(scope="module")
def asset(model, tmp_path_factory):
    return write_face_asset(model, tmp_path_factory.mktemp("asset") / "face.usda", modifier=0.8, per_target_modifier={"blink": 1.5})


def test_layout_matches_the_contract(asset):
    stage = assert_stage_valid(asset)
    root = stage.GetDefaultPrim()
    assert root.IsA(UsdSkel.Root) and Usd.ModelAPI(root).GetKind() == "component"
    assert UsdGeom.GetStageUpAxis(stage) == "Y" and UsdGeom.GetStageMetersPerUnit(stage) == pytest.approx(0.01)
    skeleton = UsdSkel.Skeleton(stage.GetPrimAtPath("/Face/Skel"))
    assert list(skeleton.GetJointsAttr().Get()) == []
    assert UsdSkel.BindingAPI(skeleton.GetPrim()).GetAnimationSourceRel().GetTargets() == [Sdf.Path("/Face/Anim")]
    assert list(UsdSkel.Animation(stage.GetPrimAtPath("/Face/Anim")).GetBlendShapesAttr().Get()) == ["jawOpen", "blink", "nothing"]
    for name, kind in (("Skin", "skin"), ("Teeth", "teeth")):
        mesh = stage.GetPrimAtPath(f"/Face/{name}")
        assert mesh.HasAPI(UsdSkel.BindingAPI)
        assert mesh.GetAttribute("usdface:part").Get() == kind
        assert UsdSkel.BindingAPI(mesh).GetSkeletonRel().GetTargets() == [Sdf.Path("/Face/Skel")]
        material, _ = UsdShade.MaterialBindingAPI(mesh).ComputeBoundMaterial()
        assert material and material.GetPrim().GetName() == f"{name}Look"


def test_multi_part_targets_are_one_blend_shape_per_mesh(asset):
    stage = Usd.Stage.Open(str(asset))
    skin = UsdSkel.BindingAPI(stage.GetPrimAtPath("/Face/Skin"))
    teeth = UsdSkel.BindingAPI(stage.GetPrimAtPath("/Face/Teeth"))
    assert list(skin.GetBlendShapesAttr().Get()) == ["jawOpen", "blink", "nothing"]
    assert list(teeth.GetBlendShapesAttr().Get()) == ["jawOpen"]
    jaw_on_skin = UsdSkel.BlendShape(stage.GetPrimAtPath("/Face/Skin/jawOpen"))
    jaw_on_teeth = UsdSkel.BlendShape(stage.GetPrimAtPath("/Face/Teeth/jawOpen"))
    for shape, moved in ((jaw_on_skin, range(10, 25)), (jaw_on_teeth, range(0, 15))):
        # Sparse, local indices: the moved points plus the neighbours whose normals turn.
        indices = np.asarray(shape.GetPointIndicesAttr().Get())
        offsets = np.asarray(shape.GetOffsetsAttr().Get())
        mesh_points = UsdGeom.Mesh(shape.GetPrim().GetParent()).GetPointsAttr().Get()
        assert set(moved) <= set(indices.tolist()) and indices.size < len(mesh_points)
        assert np.all(offsets[~np.isin(indices, list(moved))] == 0)
        assert len(shape.GetNormalOffsetsAttr().Get()) == indices.size
    assert sorted(inbetween.GetWeight() for inbetween in jaw_on_skin.GetInbetweens()) == pytest.approx([-0.4, 0.5])


def test_weight_one_equals_eq_7_3_on_disk(model, asset):
    stage = Usd.Stage.Open(str(asset))
    evaluator = FaceEvaluator.from_stage(stage)
    assert evaluator.channels == ("jawOpen", "blink", "nothing")
    weights = np.eye(3, dtype=np.float32)
    evaluated = evaluator.evaluate(weights)
    for channel, modifier in ((0, 0.8), (1, 1.5)):
        expected = model.points + (model.target_points(model.target_names[channel]) - model.points) * modifier
        got = np.concatenate([evaluated["/Face/Skin"][channel], evaluated["/Face/Teeth"][channel]])
        assert np.allclose(got, expected, atol=1e-5)
    assert np.allclose(evaluated["/Face/Skin"][2], model.points[:25])


def test_evaluator_equals_bake_skinning_with_inbetweens(asset):
    rng = np.random.default_rng(5)
    weights = rng.uniform(-0.6, 1.4, size=(12, 3)).astype(np.float32)
    weights[:4, 0] = [0.5, -0.4, 0.25, 1.0]  # on and between the inbetweens
    evaluator = FaceEvaluator.from_stage(Usd.Stage.Open(str(asset)))
    ours = evaluator.evaluate(weights)
    baked, _ = bake_reference(asset, weights)
    size = np.ptp(np.concatenate(list(evaluator.rest_points().values())), axis=0).max()
    for path, points in baked.items():
        assert np.abs(points - ours[path]).max() <= 1e-5 * size
    chunks = list(evaluator.iter_evaluate(weights, chunk_frames=5))
    assert [piece.start for piece, _ in chunks] == [0, 5, 10]
    # The same numbers to float precision (BLAS may sum a smaller chunk in another order).
    assert np.abs(np.concatenate([part["/Face/Skin"] for _, part in chunks]) - ours["/Face/Skin"]).max() <= 1e-6 * size


def test_animation_weights_and_bad_weights(asset):
    layer = Sdf.Layer.CreateAnonymous(".usda")
    layer.subLayerPaths.append(str(asset))
    stage = Usd.Stage.Open(layer)
    attribute = UsdSkel.Animation(stage.GetPrimAtPath("/Face/Anim")).GetBlendShapeWeightsAttr()
    attribute.Set(Vt.FloatArray([0.1, 0.2, 0.3]), 4.0)
    evaluator = FaceEvaluator.from_stage(stage)
    assert np.allclose(evaluator.animation_weights([4.0]), [[0.1, 0.2, 0.3]])
    with pytest.raises(FaceModelError, match="weights must be"):
        evaluator.evaluate(np.zeros((2, 5)))
    with pytest.raises(FaceModelError, match="NaN"):
        evaluator.evaluate(np.full((1, 3), np.nan))
    attribute.Set(Vt.FloatArray([0.1]), 6.0)
    with pytest.raises(StageError, match="blendShapes"):
        evaluator.animation_weights([6.0])


def test_unbound_meshes_and_channel_union(tmp_path):
    stage = Usd.Stage.CreateInMemory()
    with pytest.raises(StageError, match="no SkelRoot"):
        FaceEvaluator.from_stage(stage)
    root = UsdSkel.Root.Define(stage, "/Rig")
    skeleton = UsdSkel.Skeleton.Define(stage, "/Rig/Skel")
    for name, shapes in (("A", ["smile", "jaw"]), ("B", ["jaw", "brow"])):
        mesh = UsdGeom.Mesh.Define(stage, f"/Rig/{name}")
        mesh.CreatePointsAttr([(0, 0, 0), (1, 0, 0), (0, 1, 0)])
        mesh.CreateFaceVertexCountsAttr([3])
        mesh.CreateFaceVertexIndicesAttr([0, 1, 2])
        binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
        binding.CreateSkeletonRel().SetTargets([skeleton.GetPath()])
        targets = []
        for shape_name in shapes:
            shape = UsdSkel.BlendShape.Define(stage, f"/Rig/{name}/{shape_name}")
            shape.CreateOffsetsAttr([(0, 0, 1)])
            shape.CreatePointIndicesAttr([1])
            targets.append(shape.GetPath())
        binding.CreateBlendShapesAttr(shapes)
        binding.CreateBlendShapeTargetsRel().SetTargets(targets)
    evaluator = FaceEvaluator.from_stage(stage, root.GetPath())
    assert evaluator.channels == ("smile", "jaw", "brow")
    assert np.allclose(evaluator.animation_weights([0.0, 1.0]), 0.0)
    out = evaluator.evaluate(np.array([[0.0, 1.0, 2.0]]))
    assert out["/Rig/A"][0, 1, 2] == pytest.approx(1.0) and out["/Rig/B"][0, 1, 2] == pytest.approx(3.0)
    with pytest.raises(StageError, match="not a SkelRoot"):
        FaceEvaluator.from_stage(stage, "/Rig/A")


def test_probe_reads_landmarks_and_regions(model, asset):
    stage = Usd.Stage.Open(str(asset))
    probe = FaceProbe.from_stage(stage)
    rest = FaceEvaluator.from_stage(stage).rest_points()
    assert probe.lip_gap(rest) == pytest.approx(model.lip_gap(model.points))
    assert probe.region_points(rest, "upperTeeth").shape == (5, 3)
    with pytest.raises(StageError, match="no landmark"):
        probe.point(rest, "chin")
