"""Rendering an ICT-FaceKit head (from ../shared, skipped when absent): closed MBP vs open AA."""

from __future__ import annotations

import numpy as np
import pytest

import usdface.render
from usdface import mitsuba_setup
from usdface.render.exr import read_exr
from usdface.render.scene import PART_IDS

from .test_render_support import ShotPlan, write_shot

VARIANT = "llvm_ad_rgb" if mitsuba_setup.find_libllvm() is not None else "scalar_rgb"
PLAN = ShotPlan(frames=2, closed=(0,), open=(1,))


@pytest.mark.needs_shared
@pytest.mark.slow
def test_ict_head_opens_its_mouth_on_aa(ict_dir, tmp_path):
    from usdface.face import import_ict, write_face_asset

    face = write_face_asset(import_ict(ict_dir, visemes="blendshapes"), tmp_path / "ict_face.usda")
    shot = write_shot(tmp_path / "ict", PLAN, face_asset=face)
    result = usdface.render(shot, tmp_path / "out", resolution=(128, 128), spp=4, variant=VARIANT, camera="three-quarter", contact_sheet=True)
    assert result.ok and result.contact_sheet.is_file()
    closed, opened = read_exr(result.exrs[0]), read_exr(result.exrs[1])
    assert closed.attributes["usdface:camera"] == "three-quarter"
    skin = closed.channels["ID"] == PART_IDS["skin"]
    assert skin.sum() > 0.1 * skin.size, "the head fills a good part of the frame"
    assert closed.stack(("R", "G", "B"))[skin].mean() > 0.03, "not black"
    covered = (closed.channels["A"] == 1.0) & (opened.channels["A"] == 1.0)  # silhouettes jitter with the seed
    changed = (np.abs(closed.channels["Z"] - opened.channels["Z"]) > 0.2) & covered
    rows = np.nonzero(skin.any(axis=1))[0]
    top_fifth = np.zeros_like(skin)
    top_fifth[rows.min() : rows.min() + (rows.max() - rows.min()) // 5] = True
    assert changed.sum() > 20, "AA moves the jaw"
    assert (changed & top_fifth).sum() < 0.05 * changed.sum(), "the top of the head stays put"
