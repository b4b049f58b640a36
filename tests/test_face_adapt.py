"""Adapting a face's targets onto a head of another topology (usdface.face.adapt)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

from usdface.errors import FaceModelError, InputFileError
from usdface.face import (
    FaceEvaluator,
    FaceProbe,
    builtin_face,
    import_ict,
    write_face_asset,
)
from usdface.face.adapt import (
    LANDMARK_NAMES,
    adapt,
    builtin_source,
    ict_source,
    read_landmarks,
)
from usdface.face.adapt_quality import compare, remesh_skin
from usdface.face.mesh_io import HeadMesh, read_mesh
from usdface.testing import assert_stage_valid
from usdface.usd.layers import open_stage
from usdface.visemes.names import FD16_VISEMES
from usdface.visemes.recipes import recipes_for_channels

IDENTITY = 3
#: The head file's frame: metres, turned 23° about Y and moved, so alignment has work to do.
TURN = np.radians(23.0)
ROTATION = np.array([[np.cos(TURN), 0.0, np.sin(TURN)], [0.0, 1.0, 0.0], [-np.sin(TURN), 0.0, np.cos(TURN)]])
SHIFT = np.array([0.3, 1.2, -0.5])


def _in_file_frame(points: np.ndarray) -> np.ndarray:
    return (points @ ROTATION.T) * 0.01 + SHIFT


def _landmark_file(path: Path, positions: dict[str, np.ndarray]) -> Path:
    path.write_text(json.dumps({"landmarks": {name: [float(v) for v in point] for name, point in positions.items()}}), encoding="utf-8")
    return path


def _dense(model, weights: dict[str, float]) -> np.ndarray:
    offsets = np.zeros((model.vertex_count, 3))
    for name, weight in weights.items():
        target = model.target(name)
        offsets[target.indices] += weight * target.offsets
    return offsets


def _weights(evaluator: FaceEvaluator, weights: dict[str, float]) -> np.ndarray:
    row = np.zeros((1, len(evaluator.channels)), dtype=np.float32)
    for name, weight in weights.items():
        row[0, evaluator.channels.index(name)] = weight
    return row


@pytest.fixture(scope="module")
def ict_adapted(ict_dir: Path, tmp_path_factory: pytest.TempPathFactory):
    """ICT identity 3's skin remeshed to a quarter of its triangles, as a GLB turned and moved; the generic's shapes adapted onto it."""
    specific = import_ict(ict_dir, identity=IDENTITY)
    source = ict_source(ict_dir)
    remeshed = remesh_skin(specific, ("Skin",), keep=0.25)
    folder = tmp_path_factory.mktemp("adapt_ict")
    head = folder / "ict_remesh.glb"  # glTF is in metres
    trimesh.Trimesh(_in_file_frame(remeshed.points), remeshed.face_vertex_indices.reshape(-1, 3), process=False).export(head)
    marks = _landmark_file(folder / "landmarks.json", {name: _in_file_frame(specific.points[source.landmarks[name]]) for name in LANDMARK_NAMES})
    model = adapt(head, source, marks)
    asset = write_face_asset(model, folder / "face.usdc")
    return specific, source, remeshed, model, asset


@pytest.mark.slow
def test_ict_remesh_matches_the_same_topology_result(ict_adapted) -> None:
    specific, source, remeshed, model, _ = ict_adapted
    assert remeshed.face_vertex_counts.size < 0.3 * 22288  # a different, coarser topology
    recipes = recipes_for_channels(specific.target_names)
    shapes = {"jawOpen": {"jawOpen": 1.0}, "eyeBlink": {"eyeBlink_L": 1.0, "eyeBlink_R": 1.0}}
    shapes.update({name: recipes[name] for name in FD16_VISEMES})
    mouth = specific.points[[source.landmarks[f"multiPie{number:02d}"] for number in range(48, 68)]]
    errors = compare(model, specific, remeshed.points, remeshed, shapes, mouth)
    pooled = errors["all"]
    assert pooled.lips_rms <= 0.5 and pooled.lips_p95 <= 1.5, pooled
    assert pooled.face_rms <= 0.5, pooled
    assert errors["jawOpen"].lips_p95 <= 1.5 and errors["jawOpen"].face_rms <= 0.5, errors["jawOpen"]
    assert errors["MBP"].lips_rms <= 0.5, errors["MBP"]


@pytest.mark.slow
def test_ict_adapted_asset_closes_lips_and_lids(ict_adapted) -> None:
    specific, _, _, model, asset = ict_adapted
    stage = assert_stage_valid(asset)
    assert model.target_names == specific.target_names  # all 53 ARKit shapes
    evaluator = FaceEvaluator.from_stage(open_stage(asset))
    probe = FaceProbe.from_stage(stage)
    recipes = recipes_for_channels(evaluator.channels)
    rest = evaluator.evaluate(_weights(evaluator, {}))
    closed = evaluator.evaluate(_weights(evaluator, recipes["MBP"]))
    opened = evaluator.evaluate(_weights(evaluator, {"jawOpen": 1.0}))
    # The lips meet (on ICT-FaceKit the MBP recipe presses the lower lip past the upper one,
    # on the original topology too): the gap is at most 0.5 mm and within 0.5 mm of eq. 7.3's.
    same_topology = specific.lip_gap(specific.points + _dense(specific, recipes["MBP"]))
    gap = float(probe.lip_gap(closed)[0])
    assert gap <= 0.05 and abs(gap - same_topology) <= 0.05, (gap, same_topology)
    assert float(probe.lip_gap(opened)[0]) > 1.0  # the mouth opens over a centimetre
    blink = evaluator.evaluate(_weights(evaluator, {"eyeBlink_L": 1.0, "eyeBlink_R": 1.0}))
    def lid_gap(points: dict[str, np.ndarray], side: str) -> float:
        return float(np.linalg.norm(probe.point(points, f"upperLid{side}") - probe.point(points, f"lowerLid{side}")))

    for side in ("Left", "Right"):
        assert lid_gap(rest, side) > 0.5  # open at rest (cm)
        assert lid_gap(blink, side) < 0.1  # closed: within a millimetre


def test_ict_adapted_keeps_inner_parts_and_sizes(ict_adapted) -> None:
    specific, _, remeshed, model, _ = ict_adapted
    names = {part.name for part in model.parts}
    assert {"Skin", "MouthSocket", "Teeth", "GumsTongue", "Sclera", "EyeSockets"} <= names
    assert model.part("Skin").vertices.size == remeshed.points.shape[0]
    # The head keeps its size: the file was in metres, the asset is in centimetres.
    assert model.size() == pytest.approx(specific.size(), rel=0.02)
    # The teeth sit behind the lips as on the same-topology head (within 2 mm).
    teeth = model.points[model.region("upperTeeth")]
    assert teeth.shape[0] == specific.region("upperTeeth").size

    def behind_lips(face) -> float:
        return float(np.linalg.norm(face.points[face.region("upperTeeth")].mean(axis=0) - face.points[face.landmark("upperLipCentre")]))

    assert behind_lips(model) == pytest.approx(behind_lips(specific), abs=0.2)


@pytest.mark.slow
def test_builtin_source_onto_a_remeshed_variant(tmp_path: Path, run_cli) -> None:
    """The built-in generic's targets onto built-in variant 1's skin (Skin and Lips) remeshed, through the CLI and an OBJ."""
    source = builtin_source()
    specific = builtin_face(1)
    remeshed = remesh_skin(specific, ("Skin", "Lips"), keep=0.3)
    obj = tmp_path / "head.obj"
    triangles = remeshed.face_vertex_indices.reshape(-1, 3) + 1
    lines = [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in remeshed.points * 10.0]  # millimetres
    lines += [f"f {a} {b} {c}" for a, b, c in triangles]
    obj.write_text("\n".join(lines) + "\n", encoding="utf-8")
    # Some landmarks as positions (millimetres, the file's units), the rest as the head's nearest vertex ids.
    positions = {name: specific.points[source.landmarks[name]] * 10.0 for name in LANDMARK_NAMES}
    nearest = {name: int(np.argmin(np.linalg.norm(remeshed.points * 10.0 - point, axis=1))) for name, point in positions.items()}
    table = {name: (nearest[name] if number % 2 else [float(v) for v in positions[name]]) for number, name in enumerate(LANDMARK_NAMES)}
    marks = tmp_path / "landmarks.json"
    marks.write_text(json.dumps(table), encoding="utf-8")
    refused = run_cli("face", "adapt", str(obj), "--landmarks", str(marks), "--overlap", "sometimes", "-o", str(tmp_path / "x.usdc"), check=False)
    assert refused.returncode == 65 and "overlap must be one of source, none" in refused.stderr
    assert not (tmp_path / "x.usdc").exists()
    result = run_cli("face", "adapt", str(obj), "--source", "builtin", "--landmarks", str(marks), "--overlap", "none", "-o", str(tmp_path / "face.usdc"))
    assert Path(result.stdout.strip()) == tmp_path / "face.usdc"  # the path alone on stdout
    assert "closure: " in result.stderr and "MBP: lip gap" in result.stderr  # what closure did, on stderr
    asset = Path(result.stdout.strip().splitlines()[-1])
    stage = assert_stage_valid(asset)
    evaluator = FaceEvaluator.from_stage(open_stage(asset))
    assert set(evaluator.channels) == set(specific.target_names)
    probe = FaceProbe.from_stage(stage)
    gap = probe.lip_gap(evaluator.evaluate(_weights(evaluator, {"MBP": 1.0})))
    assert abs(float(gap[0])) <= 0.05
    assert float(probe.lip_gap(evaluator.evaluate(_weights(evaluator, {"AA": 1.0})))[0]) > 0.5


def _parted_remesh(specific, opening: dict[str, float], parts: tuple[str, ...], keep: float, path: Path, source) -> tuple[HeadMesh, Path]:
    """``specific`` posed by ``opening`` (lips parted at rest), its ``parts`` remeshed; a landmarks file for it."""
    posed = specific.points + _dense(specific, opening)
    remeshed = remesh_skin(specific.with_changes(points=posed), parts, keep=keep)
    return remeshed, _landmark_file(path, {name: posed[source.landmarks[name]] for name in LANDMARK_NAMES})


@pytest.mark.slow
def test_builtin_mbp_closes_a_head_resting_with_parted_lips(tmp_path: Path) -> None:
    """Built-in variant 1 with its lips parted about 4 mm at rest (AA at 0.15), remeshed: MBP still shuts them."""
    source, specific = builtin_source(), builtin_face(1)
    head, marks = _parted_remesh(specific, {"AA": 0.15}, ("Skin", "Lips"), 0.3, tmp_path / "marks.json", source)
    model = adapt(head, source, marks)
    asset = write_face_asset(model, tmp_path / "parted.usdc")
    evaluator, probe = FaceEvaluator.from_stage(open_stage(asset)), FaceProbe.from_stage(assert_stage_valid(asset))
    rest = float(probe.lip_gap(evaluator.evaluate(_weights(evaluator, {})))[0])
    assert rest > 0.3, rest  # parted at rest (cm)
    for shape in ("MBP", "smileClosed"):
        gap = float(probe.lip_gap(evaluator.evaluate(_weights(evaluator, {shape: 1.0})))[0])
        assert -0.05 <= gap <= 0.05, (shape, gap)
    assert float(probe.lip_gap(evaluator.evaluate(_weights(evaluator, {"AA": 1.0})))[0]) > rest + 0.3  # still opens
    assert "MBP: lip gap" in model.metadata["adaptClosure"]
    # The correction is part of the offsets, so the modifier M scales it with the rest of the shape.
    half = FaceEvaluator.from_stage(open_stage(write_face_asset(model, tmp_path / "half.usdc", modifier=0.5)))
    gap = float(probe.lip_gap(half.evaluate(_weights(half, {"MBP": 1.0})))[0])
    assert gap == pytest.approx(0.5 * rest, abs=0.03), (gap, rest)


@pytest.mark.slow
def test_ict_closes_lips_and_lids_of_a_head_resting_open(ict_dir: Path, tmp_path: Path) -> None:
    """ICT identity 3 with the jaw dropped about 3 mm and the lids half open wider at rest, remeshed: MBP and blinks still close."""
    source = ict_source(ict_dir)
    specific = import_ict(ict_dir, identity=IDENTITY)
    head, marks = _parted_remesh(specific, {"jawOpen": 0.2, "eyeWide_L": 1.0, "eyeWide_R": 1.0}, ("Skin",), 0.25,
                                 tmp_path / "marks.json", source)
    model = adapt(head, source, marks)
    asset = write_face_asset(model, tmp_path / "open.usdc")
    evaluator, probe = FaceEvaluator.from_stage(open_stage(asset)), FaceProbe.from_stage(assert_stage_valid(asset))
    recipes = recipes_for_channels(evaluator.channels)
    rest = evaluator.evaluate(_weights(evaluator, {}))
    assert float(probe.lip_gap(rest)[0]) > 0.2
    own = specific.lip_gap(specific.points + _dense(specific, recipes["MBP"]))  # ICT's MBP presses the lips 5 mm past each other
    gap = float(probe.lip_gap(evaluator.evaluate(_weights(evaluator, recipes["MBP"])))[0])
    assert own - 0.05 <= gap <= 0.05, (gap, own)
    blink = evaluator.evaluate(_weights(evaluator, {"eyeBlink_L": 1.0, "eyeBlink_R": 1.0}))
    for side in ("Left", "Right"):
        # The lid landmarks land about 1.5 mm apart across the eye on this remesh: their vertical gap is measured.
        opened = float(probe.point(rest, f"upperLid{side}")[0, 1] - probe.point(rest, f"lowerLid{side}")[0, 1])
        closed = float(probe.point(blink, f"upperLid{side}")[0, 1] - probe.point(blink, f"lowerLid{side}")[0, 1])
        assert opened > 0.6 and -0.05 <= closed <= 0.05, (side, opened, closed)
    assert "eyeBlink_L: lid gap" in model.metadata["adaptClosure"]
    # With no overlap allowed, the pressed MBP is brought back to meeting.
    strict = adapt(head, source, marks, overlap="none")
    gap = float(strict.lip_gap(strict.points + _dense(strict, recipes["MBP"])))
    assert 0.0 <= gap <= 0.05, gap
    with pytest.raises(FaceModelError, match="overlap"):
        adapt(head, source, marks, overlap="sometimes")


def _synthetic_mouth(shared: bool):
    """A flat mouth: corners at x = ±1, upper and lower lip lines 4 mm apart at rest (or one line), skin above and below."""
    from usdface.face.closure import Contour

    x = np.linspace(-1.0, 1.0, 7)
    bow = np.zeros(7) if shared else 0.2 * (1.0 - x**2)  # the lips part most at the middle
    upper = np.c_[x, bow, np.zeros(7)]
    lower = np.c_[x, -bow, np.zeros(7)]
    points = np.concatenate([upper, lower[1:-1], upper + [0, 0.5, 0], lower - [0, 0.5, 0]])
    up = np.arange(7)
    low = up.copy() if shared else np.r_[0, 7 + np.arange(5), 6]
    return points, Contour("lips", up, low, 0.6)


def test_closure_closes_and_scales_like_the_shape() -> None:
    from usdface.face.closure import close
    from usdface.face.model import FaceTarget, Inbetween

    points, lips = _synthetic_mouth(shared=False)
    count = points.shape[0]
    nudge = np.zeros((count, 3))
    nudge[lips.upper[1:-1], 1] = -0.05  # the carried MBP moves the upper lip 0.5 mm down
    target = FaceTarget("MBP", np.arange(count), nudge, (Inbetween(0.5, 0.5 * nudge),))
    (closed,), report = close(points, (target,), count, lips, {}, probe=(3, 9))
    offsets, inbetween = np.zeros((count, 3)), np.zeros((count, 3))
    offsets[closed.indices], inbetween[closed.indices] = closed.offsets, closed.inbetweens[0].offsets
    posed = points + offsets
    gaps = posed[lips.upper[1:-1], 1] - posed[lips.lower[1:-1], 1]
    assert np.all((gaps >= 0.0) & (gaps <= 0.05)), gaps
    assert report.shapes["MBP"]["before"] == pytest.approx(3.5) and report.shapes["MBP"]["after"] == pytest.approx(0.2)
    # The inbetween carries half the correction: at half weight the lips are about half closed.
    half = points + inbetween
    assert half[3, 1] - half[9, 1] == pytest.approx(0.5 * 0.4 + 0.5 * 0.02, abs=1e-6)
    # The correction falls off smoothly: the skin 5 mm above the middle of the lip line moves less than the line.
    assert 0.0 < -offsets[15, 1] < -offsets[3, 1] - 0.05


def test_closure_leaves_lips_that_are_one_surface() -> None:
    """A head without an inner mouth (the lips one surface: the same vertices above and below) is not corrected."""
    from usdface.face.closure import close
    from usdface.face.model import FaceTarget

    points, lips = _synthetic_mouth(shared=True)
    offsets = np.zeros((points.shape[0], 3))
    offsets[:7, 1] = 0.1
    target = FaceTarget("MBP", np.arange(points.shape[0]), offsets)
    (kept,), report = close(points, (target,), points.shape[0], lips, {})
    assert np.array_equal(kept.offsets, target.offsets)
    assert "one surface" in str(report.shapes["MBP"]["note"]) and "one surface" in report.summary()


def test_landmark_files(tmp_path: Path) -> None:
    good = tmp_path / "good.json"
    good.write_text(json.dumps({"noseTip": 12, "chin": [0, -1.5, 2]}), encoding="utf-8")
    marks = read_landmarks(good)
    assert marks["noseTip"] == 12 and np.asarray(marks["chin"]).tolist() == [0.0, -1.5, 2.0]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"landmarks": {"noseTip": [1, 2]}}), encoding="utf-8")
    with pytest.raises(InputFileError, match="noseTip"):
        read_landmarks(bad)
    (tmp_path / "broken.json").write_text("{", encoding="utf-8")
    with pytest.raises(InputFileError, match="not JSON"):
        read_landmarks(tmp_path / "broken.json")
    head = HeadMesh(np.eye(3), np.array([3]), np.arange(3))
    with pytest.raises(FaceModelError, match="at least 5"):
        adapt(head, "builtin", {"noseTip": 0, "chin": 1})
    with pytest.raises(FaceModelError, match="needs landmarks"):
        adapt(head, "builtin")


def test_landmarks_from_a_finder() -> None:
    """A landmark finder is called on the head's points and triangles; ``"auto"`` (found on renders) names the finder to pass."""
    head = HeadMesh(np.eye(3), np.array([3]), np.arange(3))
    calls = []

    def finder(points: np.ndarray, triangles: np.ndarray) -> dict[str, np.ndarray]:
        calls.append((points.tolist(), triangles.tolist()))
        return {"noseTip": points[0], "chin": points[1]}

    with pytest.raises(FaceModelError, match="only 2 of the given landmarks"):
        adapt(head, "builtin", finder)
    assert calls == [(np.eye(3).tolist(), [[0, 1, 2]])]
    with pytest.raises(FaceModelError, match="pass usdface.render.landmarks.auto_landmarks as landmarks"):
        adapt(head, "builtin", "auto")


def test_auto_landmarks_without_the_detector_say_what_to_install(tmp_path: Path, run_cli) -> None:
    if importlib.util.find_spec("dlib") is not None:
        pytest.skip("dlib is installed: tests/test_face_landmarks_auto.py covers --landmarks auto")
    head = tmp_path / "head.obj"
    trimesh.creation.icosphere(subdivisions=3, radius=10.0).export(head)
    result = run_cli("face", "adapt", str(head), "--landmarks", "auto", "-o", str(tmp_path / "f.usdc"), check=False)
    assert result.returncode == 69, result.stderr
    assert "dlib-bin and face-recognition-models" in result.stderr and "Traceback" not in result.stderr


def test_mesh_readers_agree(tmp_path: Path) -> None:
    """glTF (metres) and USD (metersPerUnit, Z-up) give the same head."""
    from pxr import Usd, UsdGeom

    points = np.array([[0, 0, 0], [10, 0, 0], [0, 12, 0], [0, 0, 9.0]])
    faces = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 1], [1, 3, 2]])
    trimesh.Trimesh(points / 100.0, faces, process=False).export(tmp_path / "head.glb")
    glb = read_mesh(tmp_path / "head.glb")
    assert glb.cm_per_unit == 100.0
    assert np.allclose(glb.points * glb.cm_per_unit, points, atol=1e-5)
    stage = Usd.Stage.CreateNew(str(tmp_path / "head.usda"))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 0.001)
    mesh = UsdGeom.Mesh.Define(stage, "/Head")
    mesh.CreatePointsAttr([tuple(p) for p in (points * 10.0)[:, [0, 2, 1]] * [1, -1, 1]])
    mesh.CreateFaceVertexCountsAttr([3] * 4)
    mesh.CreateFaceVertexIndicesAttr(faces.reshape(-1).tolist())
    stage.Save()
    usd = read_mesh(tmp_path / "head.usda")
    assert usd.cm_per_unit == pytest.approx(0.1)
    assert np.allclose(usd.points * usd.cm_per_unit, points, atol=1e-5)
    with pytest.raises(InputFileError, match="unknown mesh format"):
        read_mesh(tmp_path / "head.fbx")
