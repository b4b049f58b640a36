"""Rendering the built-in face: a closed (MBP) frame against an open (AA) frame."""

from __future__ import annotations

import numpy as np
import pytest

import usdface.render
from usdface import mitsuba_setup
from usdface.render.exr import read_exr
from usdface.render.scene import PART_IDS
from usdface.testing import assert_stage_valid

from .test_render_support import ShotPlan, write_shot

pytestmark = pytest.mark.slow  # renders the built-in face: seconds of setup, in the full suite only

VARIANT = "llvm_ad_rgb" if mitsuba_setup.find_libllvm() is not None else "scalar_rgb"
PLAN = ShotPlan(frames=2, closed=(0,), open=(1,))
INTERIOR = [PART_IDS[part] for part in ("mouth", "teeth", "tongue")]


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    from usdface.face.authoring import write_face_asset
    from usdface.face.builtin import builtin_face

    folder = tmp_path_factory.mktemp("builtin") / "hello"
    folder.mkdir()
    face = write_face_asset(builtin_face(), folder / "face.usda")
    shot = write_shot(folder, PLAN, face_asset=face)
    assert_stage_valid(shot)
    result = usdface.render(shot, folder / "out", resolution=(128, 128), spp=4, variant=VARIANT, camera="front", contact_sheet=True)
    assert result.ok
    return read_exr(result.exrs[0]), read_exr(result.exrs[1]), result


def test_every_part_of_the_builtin_face_renders(frames):
    closed, opened, _ = frames
    ids = set(np.unique(closed.channels["ID"]).astype(int))
    assert {PART_IDS["skin"], PART_IDS["eyes"]} <= ids
    assert closed.attributes["usdface:visemes"] == "MBP" and opened.attributes["usdface:visemes"] == "AA"
    assert closed.stack(("R", "G", "B"))[closed.channels["A"] > 0.99].mean() > 0.03, "not black"


def test_open_mouth_shows_the_interior_and_the_forehead_does_not_move(frames):
    closed, opened, _ = frames
    interior_open = np.isin(opened.channels["ID"], INTERIOR)
    interior_closed = np.isin(closed.channels["ID"], INTERIOR)
    assert interior_open.sum() > 4 * max(interior_closed.sum(), 1), "AA opens the mouth onto teeth, tongue and socket"
    rows, columns = np.nonzero(interior_open)
    mouth = np.zeros_like(interior_open)
    mouth[rows.min() : rows.max() + 1, columns.min() : columns.max() + 1] = True
    skin_rows, skin_columns = np.nonzero(closed.channels["ID"] == PART_IDS["skin"])
    top = skin_rows.min()
    height = skin_rows.max() - top
    forehead = np.zeros_like(mouth)
    forehead[top + height // 12 : top + height // 5, skin_columns.min() + 20 : skin_columns.max() - 20] = True
    forehead &= closed.channels["A"] > 0.999
    assert forehead.sum() > 50 and not (forehead & mouth).any()
    depth_change = np.abs(closed.channels["Z"] - opened.channels["Z"])
    # What remains on the forehead is the AOV pass's jitter within pixels on a sloped surface.
    assert depth_change[forehead].mean() < 0.1
    assert depth_change[mouth].mean() > 20 * depth_change[forehead].mean()
    albedo_change = np.abs(closed.stack(("albedo.R", "albedo.G", "albedo.B")) - opened.stack(("albedo.R", "albedo.G", "albedo.B"))).max(axis=-1)
    assert albedo_change[forehead].max() < 0.02 and albedo_change[mouth].mean() > 0.1
    # The beauty, robustly: medians, since 4 samples per pixel leave fireflies on glossy skin.
    luminance_closed, luminance_open = (image.stack(("R", "G", "B")).mean(axis=-1) for image in (closed, opened))
    forehead_shift = abs(np.median(luminance_closed[forehead]) - np.median(luminance_open[forehead]))
    assert np.median(np.abs(luminance_closed - luminance_open)[mouth]) > 5 * forehead_shift


def test_asset_colours_reach_the_render(frames):
    closed, _, _ = frames
    eyes = closed.channels["ID"] == PART_IDS["eyes"]
    albedo = closed.stack(("albedo.R", "albedo.G", "albedo.B"))[eyes]
    assert albedo.min(axis=0).sum() < albedo.max(axis=0).sum() - 0.5, "irises and pupils are darker than the whites"
