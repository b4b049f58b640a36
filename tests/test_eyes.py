"""ICT-FaceKit eyes show their iris and pupil: a real Mitsuba render at the front camera."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import UsdGeom

import usdface.render
from usdface import mitsuba_setup
from usdface.render.exr import read_exr
from usdface.render.scene import PART_IDS

from .test_render_support import ShotPlan, write_shot

VARIANT = "llvm_ad_rgb" if mitsuba_setup.find_libllvm() is not None else "scalar_rgb"


def _luminance(rgb: np.ndarray) -> np.ndarray:
    return rgb @ np.array([0.2126, 0.7152, 0.0722])


@pytest.mark.needs_shared
@pytest.mark.slow
def test_ict_pupils_are_darker_than_the_sclera(ict_dir, tmp_path):
    from usdface.face import import_ict, write_face_asset

    face = write_face_asset(import_ict(ict_dir, visemes="blendshapes"), tmp_path / "ict_face.usdc")
    shot = write_shot(tmp_path / "ict", ShotPlan(frames=1, closed=(0,), open=(0,)), face_asset=face)
    result = usdface.render(shot, tmp_path / "out", resolution=(640, 480), spp=8, variant=VARIANT, camera="front", denoise=False)
    assert result.ok
    image = read_exr(result.exrs[0])
    eyes = image.channels["ID"] == PART_IDS["eyes"]
    albedo = image.stack(("albedo.R", "albedo.G", "albedo.B"))
    beauty = _luminance(image.stack(("R", "G", "B")))
    # What each eye pixel sees, by its albedo: the pupil (near black) or the sclera (near white).
    pupil = eyes & (albedo.max(axis=-1) < 0.05)
    sclera = eyes & (albedo.min(axis=-1) > 0.6)
    columns = np.nonzero(eyes.any(axis=0))[0]
    middle = (columns.min() + columns.max()) // 2
    for name, side in (("image left", slice(0, middle)), ("image right", slice(middle, None))):
        pupil_side, sclera_side = pupil[:, side], sclera[:, side]
        assert pupil_side.sum() >= 3, f"{name} eye: no pupil visible ({pupil_side.sum()} pixels)"
        assert sclera_side.sum() >= 10, f"{name} eye: no sclera visible"
        dark = float(np.median(beauty[:, side][pupil_side]))
        white = float(np.median(beauty[:, side][sclera_side]))
        assert dark < 0.35 * white, f"{name} eye: pupil {dark:.3f} is not clearly darker than sclera {white:.3f}"


def test_lash_cards_fade_from_root_to_tip(tmp_path):
    """Lash cards get a procedural alpha: the material reads it from a primvar, the renderer as a mask."""
    from pxr import UsdShade

    from usdface.face import builtin_face, write_face_asset
    from usdface.render.shot import material_look, vertex_opacity
    from usdface.testing import assert_stage_valid

    model = builtin_face(0)
    stage = assert_stage_valid(write_face_asset(model, tmp_path / "face.usdc"))
    prim = stage.GetPrimAtPath("/Face/Lashes")
    points = np.asarray(UsdGeom.Mesh(prim).GetPointsAttr().Get())
    alpha = vertex_opacity(prim, len(points))
    assert alpha is not None and material_look(prim)[1] == 1.0
    skin = model.points[model.part("Skin").vertices]
    distance = np.array([np.linalg.norm(skin - point, axis=1).min() for point in points])
    roots, tips = distance < np.quantile(distance, 0.2), distance > np.quantile(distance, 0.8)
    assert alpha[roots].min() > 0.8 and alpha[tips].max() < 0.3
    material, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
    assert material.GetPrim().GetChild("CardAlpha").GetAttribute("info:id").Get() == "UsdPrimvarReader_float"
    assert vertex_opacity(stage.GetPrimAtPath("/Face/Skin"), 10) is None
