"""The ICT-FaceKit importer (skips without ../shared), its cache, the ARKit recipes and the CLI."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from pxr import Usd

from usdface.cache import cache_dir
from usdface.errors import FaceModelError, InputFileError, TopologyMismatchError
from usdface.face import FaceEvaluator, import_ict, recipes_for_channels, write_face_asset
from usdface.face.ict import load_ict_arrays, part_split
from usdface.face.obj import read_obj_points
from usdface.face.reference import bake_reference
from usdface.testing import assert_stage_valid
from usdface.visemes.recipes import arkit_name, expression_recipes, known_arkit_name, resolve_recipe, viseme_recipes


@pytest.fixture(scope="module")
def generic(ict_dir, user_cache):
    return import_ict(ict_dir)


@pytest.fixture(scope="module")
def identity3(ict_dir, generic):
    return import_ict(ict_dir, identity=3)


def test_generic_model_parts_and_targets(ict_dir, generic, user_cache):
    names = json.loads((ict_dir / "vertex_indices.json").read_text())["expressions"]
    assert generic.target_names == tuple(names) and len(names) == 53
    assert {part.kind for part in generic.parts} == {"skin", "mouth", "tongue", "teeth", "eyes", "other", "lashes"}
    assert generic.vertex_count >= 26_719  # polygons that borrow a neighbouring part's vertex get a copy
    assert np.allclose(generic.points[:26_719], read_obj_points(ict_dir / "generic_neutral_mesh.obj"))
    assert abs(generic.lip_gap(generic.points)) < 0.2
    assert generic.lip_gap(generic.target_points("jawOpen")) > 1.0
    assert list(user_cache.glob("ict-*.npz")), "the parsed model is cached in USDFACE_CACHE_DIR"
    assert cache_dir() == user_cache


def test_eyes_are_split_into_cornea_iris_and_pupil(generic):
    """The front of the eyeball shell is a transparent cornea over an iris with a dark pupil in its middle."""
    assert generic.part("Cornea").look.opacity == 0.0 and generic.part("Sclera").look.opacity == 1.0
    assert max(generic.part("Pupils").look.diffuse) < 0.1 < min(generic.part("Eyeballs").look.diffuse) * 0.5
    for side in (1.0, -1.0):  # the character's left (+X) and right eye

        def on_side(name: str, side: float = side) -> np.ndarray:
            points = generic.points[generic.part(name).vertices]
            return points[np.sign(points[:, 0]) == side]

        pupil, iris, cornea, inner = (on_side(name) for name in ("Pupils", "Irises", "Cornea", "Eyeballs"))
        axis = pupil.mean(axis=0)[:2]
        spread = {name: np.linalg.norm(points[:, :2] - axis, axis=1) for name, points in (("pupil", pupil), ("iris", iris), ("cornea", cornea))}
        assert np.quantile(spread["pupil"], 0.9) < np.median(spread["iris"]) < np.quantile(spread["iris"], 0.9) < spread["cornea"].max()
        assert cornea[:, 2].max() > iris[:, 2].max() > inner[:, 2].max() - 1.0  # the cornea bulges in front of the iris
    model_faces = sum(generic.part_faces(part).size for part in generic.parts)
    assert model_faces == generic.face_vertex_counts.size


@pytest.mark.slow
def test_cached_and_cold_reads_agree(ict_dir, generic):
    cold = load_ict_arrays(ict_dir, use_cache=False)
    cached = load_ict_arrays(ict_dir)
    assert set(cold) == set(cached)
    for key in ("points", "indices", "target:jawOpen:indices", "identities"):
        assert np.array_equal(cold[key], cached[key])


def test_identity_head_follows_eq_7_2(ict_dir, generic, identity3):
    arrays = load_ict_arrays(ict_dir)
    split = part_split(arrays["counts"], arrays["indices"], 26_719, arrays["points"])
    identity_points = split.expand(read_obj_points(ict_dir / "identity003.obj"))
    jaw_points = split.expand(read_obj_points(ict_dir / "jawOpen.obj"))
    assert np.allclose(identity3.points, identity_points)
    expected = identity_points + (jaw_points - generic.points)
    assert np.abs(identity3.target_points("jawOpen") - expected).max() < 2e-5  # offsets below 1e-5 cm are dropped


@pytest.mark.slow
def test_pca_heads(ict_dir, generic):
    first = import_ict(ict_dir, pca=[1.0])
    assert np.allclose(first.points, import_ict(ict_dir, identity=0).points)
    mixed = import_ict(ict_dir, pca=[0.5, -0.25])
    arrays = load_ict_arrays(ict_dir)
    expected = arrays["points"] + 0.5 * (arrays["identities"][0] - arrays["points"]) - 0.25 * (arrays["identities"][1] - arrays["points"])
    assert np.allclose(mixed.points[:26_719], expected)
    assert mixed.metadata["pca"] == "0.5,-0.25"


def test_bad_requests(ict_dir, tmp_path):
    with pytest.raises(FaceModelError, match="identity must be"):
        import_ict(ict_dir, identity=999)
    with pytest.raises(FaceModelError, match="not both"):
        import_ict(ict_dir, identity=1, pca=[1.0])
    with pytest.raises(FaceModelError, match="PCA coefficients"):
        import_ict(ict_dir, pca=[1.0] * 500)
    with pytest.raises(FaceModelError, match="visemes must be"):
        import_ict(ict_dir, visemes="phonemes")
    with pytest.raises(InputFileError, match="no ICT-FaceKit"):
        import_ict(tmp_path / "missing")
    (tmp_path / "generic_neutral_mesh.obj").write_text("v 0 0 0\n")
    with pytest.raises(InputFileError, match="vertex_indices.json is missing"):
        import_ict(tmp_path)


def test_mismatched_expression_topology_is_refused(ict_dir, tmp_path):
    for name in ("generic_neutral_mesh.obj", "vertex_indices.json"):
        (tmp_path / name).symlink_to(ict_dir / name)
    table = json.loads((ict_dir / "vertex_indices.json").read_text())
    (tmp_path / "vertex_indices.json").unlink()
    (tmp_path / "vertex_indices.json").write_text(json.dumps({**table, "expressions": ["jawOpen"]}))
    text = (ict_dir / "jawOpen.obj").read_text()
    (tmp_path / "jawOpen.obj").write_text(text.replace("\nf 874/1 12/2 871/3 873/4", "\nf 12/1 874/2 871/3 873/4", 1))
    with pytest.raises(TopologyMismatchError, match="jawOpen.obj"):
        load_ict_arrays(tmp_path, use_cache=False)


def test_recipes_accept_both_arkit_spellings(generic):
    assert arkit_name("mouthSmile_L") == arkit_name("mouthSmileLeft") == "mouthSmileLeft"
    assert known_arkit_name("browInnerUp_L") and known_arkit_name("mouthSmile_R") and not known_arkit_name("mouthSmirk_L")
    assert set(viseme_recipes()) == {"IY", "EH", "AA", "OW", "ER", "Y", "LTD", "R", "MBP", "N", "FV", "TH", "SZ", "SH", "KG", "J"}
    ict = recipes_for_channels(generic.target_names)
    apple = recipes_for_channels([arkit_name(name) for name in generic.target_names])
    for name in ict:
        assert {arkit_name(k): v for k, v in ict[name].items()} == apple[name]
        assert set(ict[name]) <= set(generic.target_names)
    assert ict["browRaise"]["browInnerUp_L"] == ict["browRaise"]["browInnerUp_R"] == 1.0  # whole ARKit shape -> both halves
    assert resolve_recipe({"browInnerUp_L": 1.0, "browInnerUp_R": 1.0}, ["browInnerUp"]) == {"browInnerUp": 1.0}
    assert expression_recipes()["blink"] == {"eyeBlinkLeft": 1.0, "eyeBlinkRight": 1.0}


def test_viseme_blend_shapes_equal_their_arkit_weights(ict_dir, generic):
    with_visemes = import_ict(ict_dir, visemes="blendshapes")
    assert with_visemes.target_names[:53] == generic.target_names and "MBP" in with_visemes.target_names
    recipe = recipes_for_channels(generic.target_names)["OW"]
    expected = generic.points.copy()
    for channel, weight in recipe.items():
        expected += weight * (generic.target_points(channel) - generic.points)
    assert np.allclose(with_visemes.target_points("OW"), expected, atol=1e-6)


@pytest.fixture(scope="module")
def ict_asset(identity3, tmp_path_factory):
    return write_face_asset(identity3, tmp_path_factory.mktemp("ict") / "face.usdc", modifier=0.5)


def test_ict_asset_validates_and_matches_eq_7_3(generic, identity3, ict_asset):
    stage = assert_stage_valid(ict_asset)
    evaluator = FaceEvaluator.from_stage(stage)
    weights = np.zeros((1, len(evaluator.channels)), dtype=np.float32)
    weights[0, evaluator.channels.index("jawOpen")] = 1.0
    evaluated = evaluator.evaluate(weights)
    expected = identity3.points + 0.5 * (generic.target_points("jawOpen") - generic.points)
    for mesh, part in zip(evaluator.meshes, identity3.parts):
        assert mesh.path.endswith(part.name)
        assert np.abs(evaluated[mesh.path][0] - expected[part.vertices]).max() < 1e-4


def test_ict_evaluator_equals_bake(ict_asset):
    evaluator = FaceEvaluator.from_stage(Usd.Stage.Open(str(ict_asset)))
    weights = np.random.default_rng(8).random((3, len(evaluator.channels)), dtype=np.float32)
    baked, _ = bake_reference(ict_asset, weights)
    ours = evaluator.evaluate(weights)
    size = np.ptp(np.concatenate([mesh.rest_points for mesh in evaluator.meshes]), axis=0).max()
    assert max(np.abs(baked[path] - ours[path]).max() for path in baked) <= 1e-5 * size


@pytest.mark.slow
def test_cli_import_ict(run_cli, ict_dir, user_cache, tmp_path):
    env = {**os.environ, "USDFACE_CACHE_DIR": str(user_cache)}
    out = tmp_path / "ict.usdc"
    run_cli("face", "import-ict", str(ict_dir), "-o", str(out), "--identity", "3", "--visemes", "blendshapes", env=env)
    info = json.loads(run_cli("face", "info", str(out), "--format", "json", env=env).stdout)
    assert "jawOpen" in info["channels"] and "MBP" in info["channels"] and info["points"] >= 26_719
    failed = run_cli("face", "import-ict", str(ict_dir), "-o", str(tmp_path / "x.usdc"), "--pca", "1,zwei", check=False, env=env)
    assert failed.returncode == 65 and "--pca" in failed.stderr
