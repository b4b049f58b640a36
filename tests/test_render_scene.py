"""The Mitsuba face scene on a synthetic head: per-frame updates, AOV and ID passes, stage cameras and lights."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom, UsdLux

from usdface import mitsuba_setup
from usdface.errors import FaceModelError
from usdface.render.camera import MOUTH_FILL, preset_view, stage_camera
from usdface.render.geometry import head_frame
from usdface.render.lights import load_rig, parse_rig, rig_emitters, stage_emitters
from usdface.render.looks import load_look, parse_look
from usdface.render.scene import PART_IDS, FaceScene, PartMesh, SceneSettings

from .test_render_support import quads_to_triangles, synthetic_face, uv_sphere

SIZE = 96
VARIANT = "llvm_ad_rgb" if mitsuba_setup.find_libllvm() is not None else "scalar_rgb"


@pytest.fixture(scope="module")
def mi():
    return mitsuba_setup.load(VARIANT)


@pytest.fixture(scope="module")
def face():
    return synthetic_face()


@pytest.fixture(scope="module")
def meshes(face):
    eye_points, _, eye_indices = uv_sphere(16, 8, (1.6, 1.6, 1.6), (3.0, 2.5, 8.0))
    return [*face.part_meshes(), PartMesh("/Face/Eye", "eyes", quads_to_triangles(eye_indices), eye_points)]


@pytest.fixture(scope="module")
def head(meshes):
    parts: dict[str, list[np.ndarray]] = {}
    for mesh in meshes:
        parts.setdefault(mesh.part, []).append(mesh.rest_points)
    return head_frame(parts)


@pytest.fixture(scope="module")
def settings():
    return SceneSettings(SIZE, SIZE, spp=4, aov_spp=2)


@pytest.fixture(scope="module")
def scene(mi, meshes, head, settings):
    return FaceScene(mi, meshes, load_look(), preset_view("front", head, 1.0), rig_emitters(load_rig("studio"), head, mi), settings)


def _open_points(face):
    head_offsets, jaw_offsets = face.offsets("AA")
    head_points = face.head_points.copy()
    head_points[face.mouth_region()] += head_offsets
    return {"/Face/Head": head_points, "/Face/Jaw": face.jaw_points + jaw_offsets}


def test_update_matches_a_freshly_loaded_scene(mi, scene, face, meshes, head, settings):
    rest = scene.render_beauty(seed=3)
    moved_points = _open_points(face)
    assert scene.set_points(moved_points) == 2
    moved = scene.render_beauty(seed=3)
    fresh_meshes = [PartMesh(m.name, m.part, m.triangles, moved_points.get(m.name, m.rest_points)) for m in meshes]
    fresh = FaceScene(mi, fresh_meshes, load_look(), scene.camera, rig_emitters(load_rig("studio"), head, mi), settings)
    reference = fresh.render_beauty(seed=3)
    assert np.abs(moved - rest).max() > 0.1, "the mouth moved, so the image changed"
    assert np.abs(moved - reference).max() < 1e-4, "an updated scene renders like one loaded at those points"
    assert scene.set_points(moved_points) == 0, "unchanged points do not touch the scene"
    scene.set_points({mesh.name: mesh.rest_points for mesh in meshes})
    assert np.abs(scene.render_beauty(seed=3) - rest).max() < 1e-4


def test_passes_agree_with_each_other(scene):
    passes = scene.render(seed=1)
    alpha = passes.beauty[..., 3]
    ids = passes.part_id[..., 0]
    assert set(np.unique(ids)) == {0, PART_IDS["skin"], PART_IDS["eyes"]}, "the jaw is hidden behind the lips"
    look = load_look()
    for part in ("skin", "eyes"):
        inside = ids == PART_IDS[part]
        expected = look.for_part(part).bsdf_dict()["base_color"]["value"]
        assert np.allclose(np.median(passes.albedo[inside], axis=0), expected, atol=0.02), part
    # The ID pass takes one sample per pixel, the beauty several: they agree away from edges.
    assert np.mean(ids[alpha == 1.0] > 0) > 0.99 and np.mean(ids[alpha == 0.0] == 0) > 0.99
    surface = (alpha > 0.999) & (ids > 0)
    assert np.mean(np.abs(np.linalg.norm(passes.normal[surface], axis=-1) - 1.0) < 0.05) > 0.95
    assert np.mean(passes.depth[surface] > 0) > 0.99 and np.mean(passes.depth[alpha == 0.0] == 0) > 0.99
    # Normals of the front of the head face the camera (+Z).
    assert np.median(passes.normal[surface][:, 2]) > 0.5
    lit = passes.beauty[..., :3][surface]
    assert lit.mean() > 0.05, "not black"


def test_presets_frame_the_whole_head_or_the_mouth(mi, meshes, head, settings):
    coverage = {}
    for name in ("front", "mouth"):
        view = preset_view(name, head, 1.0)
        scene = FaceScene(mi, meshes, load_look(), view, rig_emitters(load_rig("studio"), head, mi), settings)
        alpha = scene.render(seed=0).beauty[..., 3]
        coverage[name] = alpha
    front = coverage["front"]
    assert front[SIZE // 2, SIZE // 2] > 0.99
    assert front[0].max() == 0 and front[-1].max() == 0 and front[:, 0].max() == 0, "the whole head is in frame"
    assert coverage["mouth"][SIZE // 2, SIZE // 2] > 0.99
    # Straight on, the head across the mouth spans about MOUTH_FILL of the close-up's width
    # (its widest part lies behind the mouth, so a little less).
    span = (coverage["mouth"][SIZE // 2] > 0.5).mean()
    assert MOUTH_FILL - 0.15 < span <= MOUTH_FILL + 0.02


def test_bad_points_are_refused(scene, face):
    with pytest.raises(FaceModelError):
        scene.set_points({"/Face/Nose": face.head_points})
    with pytest.raises(FaceModelError):
        scene.set_points({"/Face/Head": face.head_points[:-1]})
    bad = face.head_points.copy()
    bad[0, 0] = np.nan
    with pytest.raises(FaceModelError):
        scene.set_points({"/Face/Head": bad})
    with pytest.raises(FaceModelError):
        PartMesh("x", "skin", np.array([[0, 1, 5]], np.uint32), np.zeros((3, 3), np.float32))


def test_stage_camera_and_lights_take_over(mi, meshes, head, settings, scene):
    stage = Usd.Stage.CreateInMemory()
    preset = scene.camera
    camera = UsdGeom.Camera.Define(stage, "/Cam")
    view_matrix = Gf.Matrix4d().SetLookAt(Gf.Vec3d(*preset.origin), Gf.Vec3d(*preset.target), Gf.Vec3d(*preset.up))
    camera.AddTransformOp().Set(view_matrix.GetInverse())
    focal = 50.0
    aperture = 2 * focal * np.tan(np.radians(preset.fov / 2))
    camera.CreateFocalLengthAttr(focal)
    camera.CreateHorizontalApertureAttr(float(aperture))
    camera.CreateVerticalApertureAttr(float(aperture))
    view = stage_camera(stage, 0)
    assert view.name == "/Cam" and view.fov == pytest.approx(preset.fov, rel=1e-4)
    assert stage_emitters(stage, 0, mi) is None
    rect = UsdLux.RectLight.Define(stage, "/Key")
    rect.CreateWidthAttr(20.0)
    rect.CreateHeightAttr(20.0)
    rect.CreateIntensityAttr(30.0)
    rect.AddTranslateOp().Set(Gf.Vec3d(0, 45, 30))  # above the face, out of the camera's view
    rect.AddRotateXOp().Set(-56.0)  # its -Z (the emitting side) now points at the head
    UsdLux.DomeLight.Define(stage, "/Sky").CreateIntensityAttr(0.05)
    emitters = stage_emitters(stage, 0, mi)
    assert sorted(entry["type"] for entry in emitters.values()) == ["constant", "rectangle"]
    lit = FaceScene(mi, meshes, load_look(), view, emitters, settings).render(seed=0)
    base = scene.render(seed=0)
    # The stage camera sees what the matching preset sees.
    assert np.abs(lit.beauty[..., 3] - base.beauty[..., 3]).mean() < 0.01
    front = (lit.part_id[..., 0] == PART_IDS["skin"]) & (lit.beauty[..., 3] > 0.999)
    assert lit.beauty[..., :3][front].mean() > 0.1, "the stage's rect light faces the head"
    rect.AddRotateYOp().Set(180.0)  # now facing away
    away = FaceScene(mi, meshes, load_look(), view, stage_emitters(stage, 0, mi), settings).render(seed=0)
    assert away.beauty[..., :3][front].mean() < lit.beauty[..., :3][front].mean() / 4


def test_rig_lights_come_from_where_the_rig_says(mi, meshes, head, scene):
    white = parse_look("white", {"other": {"bsdf": "diffuse", "reflectance": 1.0}})
    settings = SceneSettings(SIZE, SIZE, spp=16, aov_spp=1)

    def render(azimuth: float) -> np.ndarray:
        rig = parse_rig(
            {
                "environment": {"type": "constant", "radiance": 0.0},
                "lights": [{"name": "k", "azimuth": azimuth, "elevation": 0, "distance": 5, "size": 2, "irradiance": 1.0}],
            }
        )
        return FaceScene(mi, meshes, white, scene.camera, rig_emitters(rig, head, mi), settings).render_beauty(seed=0)[..., 0]

    left = render(-90.0)
    assert left[:, : SIZE // 2].mean() > 20 * left[:, SIZE // 2 :].mean(), "azimuth -90 lights the viewer's left"
    front = render(0.0)
    # A white diffuse surface facing a light of irradiance E shows radiance E / pi.
    centre = front[SIZE // 2 - 4 : SIZE // 2 + 4, SIZE // 2 - 4 : SIZE // 2 + 4]
    assert centre.mean() == pytest.approx(1 / np.pi, rel=0.05)


def test_scalar_variant_maps_shape_indices_to_parts(meshes, head):
    scalar = mitsuba_setup.load("scalar_rgb")
    try:
        tiny = SceneSettings(24, 24, spp=1, aov_spp=1)
        passes = FaceScene(scalar, meshes, load_look(), preset_view("front", head, 1.0), rig_emitters(load_rig("studio"), head, scalar), tiny).render(seed=0)
        assert set(np.unique(passes.part_id)) == {0, PART_IDS["skin"], PART_IDS["eyes"]}
        assert passes.beauty.shape == (24, 24, 4)
    finally:
        mitsuba_setup.load(VARIANT)
