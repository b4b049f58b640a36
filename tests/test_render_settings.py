"""Render settings without Mitsuba: frame specs, looks, light rigs, head framing and camera presets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from usdface.cli.render import parse_resolution
from usdface.errors import FaceModelError, RenderSettingsError
from usdface.render.camera import MOUTH_FILL, PRESET_FOV, THREE_QUARTER_TURN, preset_view
from usdface.render.contact_sheet import choose_frames
from usdface.render.frames import frame_file, parse_frames, shot_name
from usdface.render.geometry import Bounds, head_frame
from usdface.render.lights import Environment, available_rigs, gradient_map, load_rig, map_directions, parse_rig, rig_map
from usdface.render.looks import PARTS, available_looks, load_look, parse_look

from .test_render_support import synthetic_face


@pytest.mark.parametrize(
    ("spec", "expected"),
    [("all", tuple(range(0, 11))), ("3", (3,)), ("2-4", (2, 3, 4)), (" 1, 5,9-10 ", (1, 5, 9, 10)), ("4-4,4", (4,)), ([7, 2], (2, 7))],
)
def test_frame_specs(spec, expected):
    assert parse_frames(spec, 0, 10) == expected


@pytest.mark.parametrize("spec", ["1-", "a", "5-2", "1;2", "-3", "1.5", "0-11", "", "  ", ",", []])
def test_bad_frame_specs_are_typed_errors(spec):
    with pytest.raises(RenderSettingsError):
        parse_frames(spec, 0, 10)


def test_frame_names_and_resolution():
    assert frame_file("out", shot_name("shots/take 1.usda"), 12345).name == "take_1.12345.exr"
    assert shot_name("shots/line_04/shot.usda") == "line_04"
    assert parse_resolution("1920x1080") == (1920, 1080)
    with pytest.raises(RenderSettingsError):
        parse_resolution("1920*1080")


def test_shipped_looks_cover_every_part_and_give_mitsuba_dicts():
    assert "default" in available_looks()
    look = load_look()
    for part in PARTS:
        bsdf = look.for_part(part).bsdf_dict()
        assert bsdf["type"] in ("principled", "diffuse", "twosided")
    skin = look.for_part("skin").bsdf_dict()
    assert skin["type"] == "principled" and skin["base_color"]["value"] == [0.78, 0.52, 0.42]
    assert look.for_part("lashes").bsdf_dict()["type"] == "twosided"
    assert look.for_part("eyes").bsdf_dict()["clearcoat"] == 1.0


@pytest.mark.parametrize(
    "data",
    [
        {"skin": {"bsdf": "principled"}},  # no [other]
        {"other": {"bsdf": "velvet"}},
        {"other": {"bsdf": "diffuse", "reflectance": [1, 2]}},
        {"other": {"bsdf": "diffuse", "two_sided": "yes"}},
        {"other": {"bsdf": "diffuse"}, "hair": {"bsdf": "diffuse"}},
    ],
)
def test_bad_looks_are_refused(data):
    with pytest.raises(RenderSettingsError):
        parse_look("bad", data)


def test_look_from_a_file_and_unknown_names(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text('[other]\nbsdf = "diffuse"\nreflectance = 0.5\n')
    assert load_look(path).for_part("teeth").bsdf_dict() == {"type": "diffuse", "reflectance": 0.5}
    with pytest.raises(RenderSettingsError, match="unknown look"):
        load_look("nope")
    (tmp_path / "broken.toml").write_text("[other\n")
    with pytest.raises(RenderSettingsError, match="not valid TOML"):
        load_look(tmp_path / "broken.toml")


def test_shipped_rigs_load():
    assert {"studio", "environment"} <= set(available_rigs())
    studio = load_rig("studio")
    assert [light.name for light in studio.lights] == ["key", "fill", "rim"]
    assert load_rig("environment").environment.kind == "gradient"


@pytest.mark.parametrize(
    "data",
    [
        {"lights": [{"name": "k", "azimuth": 0, "elevation": 0, "distance": 0, "size": 1, "irradiance": 1}]},
        {"lights": [{"name": "k", "azimuth": 0, "elevation": 0, "distance": 1, "size": 1, "irradiance": [-1, 0, 0]}]},
        {"environment": {"type": "sky"}},
        {"lights": [{"name": "k"}]},
    ],
)
def test_bad_rigs_are_refused(data):
    with pytest.raises(RenderSettingsError):
        parse_rig(data)


def test_gradient_environment_runs_from_zenith_to_ground():
    env = Environment("gradient", zenith=(1.0, 1.0, 1.0), horizon=(0.5, 0.4, 0.3), ground=(0.0, 0.0, 0.0))
    image = gradient_map(env, 16, 32)
    column = image[:, 0, 0]
    assert np.all(np.diff(column) <= 1e-6), "brightness falls from the top row to the bottom"
    assert column[0] > 0.9 and column[-1] < 0.1
    assert np.allclose(image[:, 0], image[:, -1])


def _head():
    face = synthetic_face()
    return head_frame({"skin": [face.head_points], "teeth": [face.jaw_points]})


def test_head_frame_of_the_synthetic_face():
    head = _head()
    assert head.up == (0.0, 1.0, 0.0) and head.front == (0.0, 0.0, 1.0)
    assert np.allclose(head.bounds.size, [16.0, 22.0, 18.0], atol=0.5)
    assert head.mouth[1] < 0 < head.mouth[2], "the mouth is below the centre, on the front"
    assert np.allclose(head.right, [1.0, 0.0, 0.0])
    with pytest.raises(FaceModelError):
        Bounds.of([np.array([[np.nan, 0, 0]])])


def test_camera_presets_frame_the_head():
    head = _head()
    center = head.bounds.center
    front = preset_view("front", head, 16 / 9)
    quarter = preset_view("three-quarter", head, 16 / 9)
    mouth = preset_view("mouth", head, 16 / 9)
    front_offset = np.subtract(front.origin, center)
    assert front_offset[0] == pytest.approx(0) and front_offset[2] > 0
    # The whole head height fits the vertical field of view.
    distance = np.linalg.norm(front_offset) - head.bounds.size[2] / 2
    assert 2 * distance * math.tan(math.radians(PRESET_FOV / 2)) >= head.bounds.size[1]
    quarter_offset = np.subtract(quarter.origin, center)
    turn = math.degrees(math.atan2(-quarter_offset[0], quarter_offset[2]))
    assert turn == pytest.approx(THREE_QUARTER_TURN)
    assert np.linalg.norm(np.subtract(mouth.origin, mouth.target)) < np.linalg.norm(front_offset) / 2
    assert mouth.target == head.mouth
    # The lips and jaw fill 60% of the close-up's width at the mouth's depth.
    mouth_distance = np.linalg.norm(np.subtract(mouth.origin, mouth.target))
    frame_width = 2 * mouth_distance * math.tan(math.radians(PRESET_FOV / 2)) * 16 / 9
    assert head.jaw_width / frame_width == pytest.approx(MOUTH_FILL)
    assert 0.5 * head.bounds.size[0] < head.jaw_width <= head.bounds.size[0]
    with pytest.raises(RenderSettingsError):
        preset_view("side", head, 1.0)


def test_contact_sheet_frame_choice_thins_evenly():
    visemes = {frame: ("AA" if (frame // 3) % 2 else "MBP") for frame in range(90)}
    chosen = choose_frames(visemes, max_tiles=5)
    assert len(chosen) == 5 and chosen[0] == 0 and chosen[-1] == 87
    assert all(visemes[f] != visemes[f - 1] for f in chosen[1:])


def test_rig_map_delivers_each_lights_irradiance():
    head = _head()
    rig = parse_rig(
        {
            "environment": {"type": "constant", "radiance": 0.0},
            "lights": [{"name": "key", "azimuth": -40, "elevation": 30, "distance": 5, "size": 2, "irradiance": [2.0, 1.0, 0.5]}],
        }
    )
    image = rig_map(rig, head)
    directions, solid_angle = map_directions()
    axis = np.array([np.cos(np.radians(30)) * np.sin(np.radians(-40)), np.sin(np.radians(30)), np.cos(np.radians(30)) * np.cos(np.radians(-40))])
    cosine = np.maximum(directions @ axis, 0.0)[..., None]
    received = (image * cosine * solid_angle[..., None]).sum(axis=(0, 1))
    assert np.allclose(received, [2.0, 1.0, 0.5], rtol=1e-3)
    lit = image[..., 0] > 0
    spread = np.degrees(np.arccos(np.clip(directions[lit] @ axis, -1, 1))).max()
    assert spread == pytest.approx(np.degrees(np.arctan(1 / 5)), abs=1.0), "as wide as a 2-radii square seen from 5 radii"
    studio = rig_map(load_rig("studio"), head)
    assert studio.min() >= 0.04 - 1e-6, "the ambient environment fills the rest"
