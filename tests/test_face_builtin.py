"""The built-in head: a plausible head, 16 distinct visemes that match their phonemes, variants by eq. 7.2."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from pxr import Usd

from usdface.cache import load_entry
from usdface.errors import FaceModelError
from usdface.face import EXPRESSION_SHAPES, FD16_VISEMES, FaceEvaluator, FaceProbe, builtin_face, write_face_asset
from usdface.face.builtin import generic_builtin_face
from usdface.face.reference import bake_reference
from usdface.face.storage import model_from_arrays
from usdface.testing import assert_stage_valid


@pytest.fixture(scope="module", autouse=True)
def cache(tmp_path_factory):
    folder = tmp_path_factory.mktemp("usdface-cache")
    previous = os.environ.get("USDFACE_CACHE_DIR")
    os.environ["USDFACE_CACHE_DIR"] = str(folder)
    generic_builtin_face.cache_clear()
    yield folder
    generic_builtin_face.cache_clear()
    if previous is None:
        del os.environ["USDFACE_CACHE_DIR"]
    else:
        os.environ["USDFACE_CACHE_DIR"] = previous


@pytest.fixture(scope="module")
def face():
    return builtin_face(0)


def test_the_generic_head_is_cached_and_reloads_identically(face, cache):
    entries = list(cache.glob("builtin-*.npz"))
    assert len(entries) == 1
    reloaded = model_from_arrays(load_entry(entries[0].stem))
    assert reloaded.target_names == face.target_names and reloaded.landmarks == face.landmarks
    assert np.array_equal(reloaded.points, face.points) and np.array_equal(reloaded.face_vertex_indices, face.face_vertex_indices)
    for name in ("AA", "blink"):
        assert np.array_equal(reloaded.target_points(name, 0.5), face.target_points(name, 0.5))


@pytest.fixture(scope="module")
def poses(face):
    return {name: face.target_points(name) for name in face.target_names}


def mouth_centre_z(face, points):
    return 0.5 * (points[face.landmark("upperLipCentre"), 2] + points[face.landmark("lowerLipCentre"), 2])


def mouth_width(face, points):
    return np.linalg.norm(points[face.landmark("mouthCornerLeft")] - points[face.landmark("mouthCornerRight")])


def lip_to_upper_teeth(face, points):
    return np.linalg.norm(points[face.region("upperTeeth")] - points[face.landmark("lowerLipCentre")], axis=1).min()


def test_a_head_of_human_size_with_all_parts(face):
    assert 5_000 <= face.vertex_count <= 30_000
    kinds = {part.kind for part in face.parts}
    assert {"skin", "mouth", "teeth", "tongue", "eyes", "lashes"} <= kinds
    skin = face.points[face.part("Skin").vertices]
    front = skin[skin[:, 2] > 6.0]
    chin_to_crown = skin[:, 1].max() - front[:, 1].min()
    assert 20.0 <= chin_to_crown <= 25.0
    assert 13.0 <= np.ptp(skin[:, 0]) <= 18.0  # ears included
    nose_tip = skin[np.argmax(skin[:, 2])]
    assert abs(nose_tip[0]) < 0.2 and -1.0 < nose_tip[1] < 2.0  # the most forward point is the nose
    eyes = face.points[face.part("EyeWhites").vertices]
    assert (eyes[:, 0] > 0).sum() == (eyes[:, 0] < 0).sum()  # two eyeballs, mirrored
    assert face.lip_gap(face.points) == pytest.approx(0.0, abs=1e-6)  # closed mouth at rest
    looks = {part.name: part.look.diffuse for part in face.parts}
    assert sum(looks["MouthSocket"]) < 0.3 * sum(looks["Skin"])  # the mouth opens onto a dark interior


def test_the_targets_are_the_thesis_set(face):
    assert face.target_names == FD16_VISEMES + EXPRESSION_SHAPES
    assert [b.weight for b in face.target("blink").inbetweens] == [0.5]


def test_visemes_match_their_phoneme_groups(face, poses):
    rest = face.points
    gap = {name: face.lip_gap(points) for name, points in poses.items()}
    assert gap["AA"] > 2.0 and gap["AA"] == max(gap[name] for name in FD16_VISEMES)
    assert abs(gap["MBP"]) < 0.01  # lips fully closed
    assert mouth_centre_z(face, poses["MBP"]) < mouth_centre_z(face, rest)  # and pressed (flattened)
    assert lip_to_upper_teeth(face, poses["FV"]) < 0.3 < lip_to_upper_teeth(face, rest) < lip_to_upper_teeth(face, poses["AA"])
    assert 0.2 < gap["IY"] < 1.0 and mouth_width(face, poses["IY"]) > mouth_width(face, rest) + 0.5
    for rounded, forward in (("OW", 0.3), ("ER", 0.1)):
        assert mouth_width(face, poses[rounded]) < mouth_width(face, rest) - 0.5
        assert mouth_centre_z(face, poses[rounded]) > mouth_centre_z(face, rest) + forward
    assert gap["SZ"] < gap["EH"] < gap["AA"]
    tongue = face.part("Tongue").vertices
    assert poses["TH"][tongue, 2].max() > rest[tongue, 2].max() + 0.4  # tongue tip forward between the teeth
    assert poses["KG"][tongue, 1].max() > poses["AA"][tongue, 1].max()  # back of the tongue raised


def test_every_viseme_is_visibly_distinct(face, poses):
    mouth = np.flatnonzero(np.linalg.norm(face.points - face.points[face.landmark("upperLipCentre")], axis=1) < 4.0)
    for first in FD16_VISEMES:
        for second in FD16_VISEMES:
            if first < second:
                difference = np.linalg.norm(poses[first][mouth] - poses[second][mouth], axis=1).max()
                assert difference > 0.1, (first, second, difference)


def test_expressions(face, poses):
    rest = face.points
    lashes = face.part("Lashes").vertices
    assert (poses["blink"][lashes, 1] - rest[lashes, 1]).mean() < -0.3
    half = face.target_points("blink", 0.5)
    assert (half[lashes, 1] - rest[lashes, 1]).mean() == pytest.approx(0.5 * (poses["blink"][lashes, 1] - rest[lashes, 1]).mean(), rel=0.2)
    brows = face.part("Brows").vertices
    assert (poses["browRaise"][brows, 1] - rest[brows, 1]).mean() > 0.3
    corners = [face.landmark("mouthCornerLeft"), face.landmark("mouthCornerRight")]
    assert (poses["smileClosed"][corners, 1] - rest[corners, 1]).min() > 0.2
    assert abs(face.lip_gap(poses["smileClosed"])) < 0.01
    for name in EXPRESSION_SHAPES:
        assert abs(face.lip_gap(poses[name])) < 0.01


def test_variants_are_specific_heads_by_eq_7_2(face):
    for variant in (1, 2):
        specific = builtin_face(variant)
        assert np.array_equal(specific.face_vertex_indices, face.face_vertex_indices)
        assert np.abs(specific.points - face.points).max() > 0.3
        for name in ("AA", "blink"):
            assert np.allclose(specific.target_points(name), specific.points + face.target_points(name) - face.points)
    scaled = builtin_face(1, modifier=0.5)
    assert np.allclose(scaled.target_points("AA") - scaled.points, 0.5 * (face.target_points("AA") - face.points))
    with pytest.raises(FaceModelError, match="variant"):
        builtin_face(99)


@pytest.fixture(scope="module")
def asset(tmp_path_factory):
    return write_face_asset(builtin_face(2), tmp_path_factory.mktemp("builtin") / "face.usdc")


def test_builtin_asset_validates_and_bakes_like_the_evaluator(asset):
    stage = assert_stage_valid(asset)
    evaluator = FaceEvaluator.from_stage(stage)
    assert evaluator.channels == FD16_VISEMES + EXPRESSION_SHAPES
    rng = np.random.default_rng(2)
    weights = rng.random((4, len(evaluator.channels)), dtype=np.float32) * 0.6
    weights[0, evaluator.channels.index("blink")] = 0.3  # between the rest and the half-blink inbetween
    weights[1, evaluator.channels.index("blink")] = 0.8
    baked, _ = bake_reference(asset, weights)
    ours = evaluator.evaluate(weights)
    size = np.ptp(np.concatenate([mesh.rest_points for mesh in evaluator.meshes]), axis=0).max()
    for path, points in baked.items():
        assert np.abs(points - ours[path]).max() <= 1e-5 * size, path


def test_probe_on_the_asset_matches_the_model(asset):
    stage = Usd.Stage.Open(str(asset))
    evaluator = FaceEvaluator.from_stage(stage)
    probe = FaceProbe.from_stage(stage)
    weights = np.zeros((3, len(evaluator.channels)), dtype=np.float32)
    for row, name in enumerate(("AA", "MBP", "FV")):
        weights[row, evaluator.channels.index(name)] = 1.0
    points = evaluator.evaluate(weights)
    model = builtin_face(2)
    assert np.allclose(probe.lip_gap(points), [model.lip_gap(model.target_points(n)) for n in ("AA", "MBP", "FV")], atol=1e-4)
    assert probe.lower_lip_to_upper_teeth(points)[2] < 0.3 < probe.lower_lip_to_upper_teeth(points)[0]


@pytest.mark.slow
def test_cli_builtin_and_info(run_cli, tmp_path, cache):
    out = tmp_path / "face.usda"
    env = {**os.environ, "USDFACE_CACHE_DIR": str(cache)}
    result = run_cli("face", "builtin", "-o", str(out), "--variant", "1", env=env)
    assert result.stdout.strip() == str(out)
    assert_stage_valid(out)
    info = json.loads(run_cli("face", "info", str(out), "--format", "json", env=env).stdout)
    assert info["root"] == "/Face" and info["channels"][:3] == ["IY", "EH", "AA"]
    assert {mesh["part"] for mesh in info["meshes"]} >= {"skin", "mouth", "teeth", "tongue", "eyes", "lashes"}
    assert len(info["targets"]["AA"]) > 1  # the jaw moves skin, mouth, lower teeth and tongue
    assert "upperLipCentre" in info["landmarks"]
    text = run_cli("face", "info", str(out), env=env).stdout
    assert "targets (19)" in text
    failed = run_cli("face", "builtin", "-o", str(tmp_path / "x.usda"), "--variant", "7", check=False, env=env)
    assert failed.returncode == 65 and "variant" in failed.stderr and not (tmp_path / "x.usda").exists()
