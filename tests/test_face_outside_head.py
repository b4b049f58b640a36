"""Adapting a head that no usdface code produced: MediaPipe's canonical face model.

The head is ``tests/fixtures/mediapipe/canonical_face_model.obj``
(MediaPipe's canonical face mesh, Apache-2.0: 468 points, 898 triangles,
centimetres, Y up, facing +Z), vendored unmodified from the MediaPipe
repository with its licence and a NOTICE of its origin beside it, so the
test needs no network.

The canonical mesh is a face mask: one open border (the face oval), no back
of the head, no inner mouth, and its mouth and eyes are filled (triangles
join the upper and lower inner-lip contours and the lid contours), with the
lips parted 5.5 mm at rest. The landmarks file is written from MediaPipe's
documented vertex ids. Adaptation closes the lips on MBP and the lids on
blink explicitly (:mod:`usdface.face.closure`), from either source.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest
from pxr import Usd, UsdGeom, UsdSkel

from usdface import mitsuba_setup
from usdface.face import FaceEvaluator, FaceProbe, write_face_asset
from usdface.face.adapt import LANDMARK_NAMES, adapt
from usdface.face.mesh_io import read_mesh
from usdface.render.exr import read_exr
from usdface.render.scene import PART_IDS
from usdface.testing import assert_stage_valid
from usdface.usd.layers import open_stage
from usdface.visemes.recipes import recipes_for_channels

from .conftest import usdface_command

pytestmark = pytest.mark.slow

#: MediaPipe's canonical face model (Apache-2.0; origin and licence in the same folder).
CANONICAL_HEAD = Path(__file__).parent / "fixtures" / "mediapipe" / "canonical_face_model.obj"

#: The PhotoFit landmarks as vertex ids of MediaPipe's canonical face mesh (its 468-point face-mesh numbering;
#: left and right are the subject's, who looks along +Z, so the right eye lies at -X).
MEDIAPIPE_LANDMARKS = {
    "eyeOuterCornerRight": 33, "eyeInnerCornerRight": 133, "eyeInnerCornerLeft": 362, "eyeOuterCornerLeft": 263,
    "noseTip": 1, "subnasale": 2, "mouthCornerRight": 61, "mouthCornerLeft": 291,
    "upperLipTop": 0, "lowerLipBottom": 17, "chin": 152,
}
#: MediaPipe's inner-lip contours (upper, lower) and the lid-centre vertices (upper, lower) of each eye.
INNER_LIP_UPPER = (78, 191, 80, 81, 82, 13, 312, 311, 310, 415, 308)
INNER_LIP_LOWER = (78, 95, 88, 178, 87, 14, 317, 402, 318, 324, 308)
LIDS = {"Right": (159, 145), "Left": (386, 374)}
#: MediaPipe's eye contours (upper and lower lid, corner to corner).
EYE_RIGHT = (33, 246, 161, 160, 159, 158, 157, 173, 133, 7, 163, 144, 145, 153, 154, 155)
EYE_LEFT = (263, 466, 388, 387, 386, 385, 384, 398, 362, 249, 390, 373, 374, 380, 381, 382)

LINE = "Bob made me a pie."
VARIANT = "llvm_ad_rgb" if mitsuba_setup.find_libllvm() is not None else "scalar_rgb"
RENDER = ("--res", "128x128", "--spp", "4", "--camera", "front", "--no-denoise", "--variant", VARIANT)
INTERIOR = [PART_IDS[part] for part in ("mouth", "teeth", "tongue")]


def _usdface(*args: str) -> str:
    done = subprocess.run([*usdface_command(), *args], capture_output=True, text=True, env=dict(os.environ), timeout=600, check=False)
    assert done.returncode == 0, f"usdface {' '.join(args)} failed ({done.returncode}):\n{done.stdout}\n{done.stderr}"
    return done.stdout


@pytest.fixture(scope="session")
def canonical_head() -> Path:
    """MediaPipe's canonical face model OBJ, vendored in tests/fixtures/mediapipe/."""
    return CANONICAL_HEAD


def _cut(head: Path, path: Path, *contours: tuple[int, ...], removed: int) -> Path:
    """The head OBJ without the triangles lying wholly on one of the contours (the triangles filling that hole)."""
    rings = [set(contour) for contour in contours]
    lines = head.read_text(encoding="utf-8").splitlines()
    def fills(line: str) -> bool:
        if not line.startswith("f "):
            return False
        corners = {int(item.split("/")[0]) - 1 for item in line.split()[1:]}
        return any(corners <= ring for ring in rings)
    kept = [line for line in lines if not fills(line)]
    assert len(lines) - len(kept) == removed
    path.write_text("\n".join(kept) + "\n", encoding="utf-8")
    return path


def _landmarks_file(path: Path) -> Path:
    path.write_text(json.dumps({"landmarks": MEDIAPIPE_LANDMARKS}), encoding="utf-8")
    return path


def _weights(evaluator: FaceEvaluator, weights: dict[str, float]) -> dict[str, np.ndarray]:
    row = np.zeros((1, len(evaluator.channels)), dtype=np.float32)
    for name, weight in weights.items():
        row[0, evaluator.channels.index(name)] = weight
    return evaluator.evaluate(row)


def _skin(points: dict[str, np.ndarray]) -> np.ndarray:
    return points["/Face/Skin"][0]


def _dense(model, name: str) -> np.ndarray:
    offsets = np.zeros((model.vertex_count, 3))
    target = model.target(name)
    offsets[target.indices] = target.offsets
    return offsets


def _lid_gap(points: dict[str, np.ndarray], side: str) -> float:
    """Upper minus lower lid centre of the head's own eye contour, vertically (cm)."""
    upper, lower = LIDS[side]
    return float(_skin(points)[upper, 1] - _skin(points)[lower, 1])


def _frames(out: Path) -> dict[str, Path]:
    """The rendered EXRs by the viseme they are labelled with (the first frame of each)."""
    frames: dict[str, Path] = {}
    for path in sorted(out.glob("*.exr")):
        frames.setdefault(read_exr(path).attributes.get("usdface:visemes", ""), path)
    return frames


@pytest.fixture(scope="module")
def builtin_shot(canonical_head: Path, tmp_path_factory: pytest.TempPathFactory):
    """The head as shipped, adapted from the built-in face by the CLI, speaking LINE, rendered with a contact sheet."""
    folder = tmp_path_factory.mktemp("outside_head")
    marks = _landmarks_file(folder / "canonical.landmarks.json")
    face = folder / "adapted.usdc"
    _usdface("face", "adapt", str(canonical_head), "--source", "builtin", "--landmarks", str(marks), "-o", str(face))
    shot = folder / "shot"
    _usdface("speak", LINE, "--face", str(face), "-o", str(shot))
    out = folder / "out"
    _usdface("render", str(shot), "-o", str(out), *RENDER, "--contact-sheet")
    return face, shot, out


def test_the_outside_head_is_mediapipes_face_mask(canonical_head: Path) -> None:
    head = read_mesh(canonical_head)
    triangles = head.face_vertex_indices.reshape(-1, 3)
    assert head.points.shape == (468, 3) and triangles.shape == (898, 3) and set(head.face_vertex_counts) == {3}
    width, height, _ = np.ptp(head.points, axis=0)
    assert 14.0 < width < 17.0 and 16.0 < height < 19.0  # a face in centimetres
    edges = np.sort(triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert (counts == 1).sum() == 36  # one open border, the face oval: no back of the head
    lips = [set(t) for t in triangles.tolist() if set(t) & set(INNER_LIP_UPPER[1:-1]) and set(t) & set(INNER_LIP_LOWER[1:-1])]
    assert lips, "the mouth is filled: triangles join the upper and lower inner lip"
    assert head.points[13, 1] - head.points[14, 1] > 0.5  # the lips part 5.5 mm at rest


def test_the_adapted_head_keeps_its_topology_and_finds_its_lips(builtin_shot, canonical_head: Path) -> None:
    face, _, _ = builtin_shot
    stage = assert_stage_valid(face)
    skin = UsdGeom.Mesh(stage.GetPrimAtPath("/Face/Skin"))
    points = np.asarray(skin.GetPointsAttr().Get(), dtype=np.float64)
    head = read_mesh(canonical_head)
    assert points.shape == (468, 3) and len(skin.GetFaceVertexCountsAttr().Get()) == 898
    # The head's own vertices in its own order and size (cm), turned into the source's frame: distances kept.
    pairs = np.random.default_rng(0).integers(0, 468, size=(500, 2))
    def lengths(p: np.ndarray) -> np.ndarray:
        return np.linalg.norm(p[pairs[:, 0]] - p[pairs[:, 1]], axis=1)
    np.testing.assert_allclose(lengths(points), lengths(head.points), atol=1e-3)
    probe = FaceProbe.from_stage(stage)
    # The lip-gap probe measures MediaPipe's inner-lip midline vertices (13 upper, 14 lower).
    assert probe.landmarks["upperLipCentre"] == ("/Face/Skin", 13) and probe.landmarks["lowerLipCentre"] == ("/Face/Skin", 14)
    for name, vertex in MEDIAPIPE_LANDMARKS.items():
        path, index = probe.landmarks[name]
        assert path == "/Face/Skin" and np.linalg.norm(points[index] - points[vertex]) < 1.0, name  # within 1 cm


def test_the_adapted_head_speaks_and_renders_a_contact_sheet(builtin_shot) -> None:
    _, shot, out = builtin_shot
    stage = Usd.Stage.Open(str(shot / "shot.usda"))
    animation = next(UsdSkel.Animation(prim) for prim in stage.Traverse() if prim.IsA(UsdSkel.Animation))
    names = list(animation.GetBlendShapesAttr().Get())
    frames = range(int(stage.GetStartTimeCode()), int(stage.GetEndTimeCode()) + 1)
    weights = np.array([animation.GetBlendShapeWeightsAttr().Get(frame) for frame in frames])
    assert weights[:, names.index("MBP")].max() > 0.9 and weights[:, names.index("AA")].max() > 0.5
    exrs = sorted(out.glob("*.exr"))
    assert len(exrs) == len(frames)
    for path in exrs:
        ids = read_exr(path).channels["ID"]
        assert (ids == PART_IDS["skin"]).mean() > 0.2, path.name  # the face fills the front view
    sheet = next(out.glob("*.contact_sheet.png"))
    pixels = oiio.ImageBuf(str(sheet)).get_pixels(oiio.UINT8)[..., :3].astype(int)
    background = pixels[4, 4]  # the backdrop in a tile's corner
    assert (np.abs(pixels - background).max(axis=-1) > 30).mean() > 0.2, "the tiles show a face, not only the backdrop"


def test_on_the_closed_mask_the_mouth_stretches_instead_of_parting(builtin_shot) -> None:
    face, _, out = builtin_shot
    stage = open_stage(face)
    evaluator, probe = FaceEvaluator.from_stage(stage), FaceProbe.from_stage(stage)
    rest = float(probe.lip_gap(_weights(evaluator, {}))[0])
    assert 0.5 < rest < 0.6  # the canonical mesh's own parted lips
    assert float(probe.lip_gap(_weights(evaluator, {"AA": 1.0}))[0]) > 3.0  # the jaw drops 3.6 cm
    assert float(probe.lip_gap(_weights(evaluator, {"MBP": 1.0}))[0]) < rest  # MBP narrows the gap
    # The filled mouth is one surface: it stretches with the jaw and hides the source's teeth and socket.
    # (A sliver of the source's mouth socket, about 20 pixels, shows where the stretched lips thin out.)
    opened = read_exr(_frames(out)["AA"]).channels["ID"]
    assert not (opened == PART_IDS["teeth"]).any() and np.isin(opened, INTERIOR).sum() < 50, np.isin(opened, INTERIOR).sum()


def test_builtin_mbp_closes_the_parted_lips(builtin_shot) -> None:
    """The head rests 5.4 mm open; the built-in's MBP moves its own lips about 1 mm: adaptation closes the rest explicitly."""
    stage = open_stage(builtin_shot[0])
    evaluator, probe = FaceEvaluator.from_stage(stage), FaceProbe.from_stage(stage)
    assert float(probe.lip_gap(_weights(evaluator, {}))[0]) > 0.5
    gap = float(probe.lip_gap(_weights(evaluator, {"MBP": 1.0}))[0])
    assert -0.05 <= gap <= 0.05, gap  # closed, not interpenetrating (cm)
    assert float(probe.lip_gap(_weights(evaluator, {"smileClosed": 1.0}))[0]) <= 0.05  # the closed-mouth smile closes too
    # Along MediaPipe's inner-lip contour the lips meet within a millimetre.
    closed = _skin(_weights(evaluator, {"MBP": 1.0}))
    contour = closed[list(INNER_LIP_UPPER[1:-1]), 1] - closed[list(INNER_LIP_LOWER[1:-1]), 1]
    assert np.abs(contour).max() <= 0.1, contour
    # Half the MBP weight leaves the lips about half open: the correction scales with the shape.
    half = float(probe.lip_gap(_weights(evaluator, {"MBP": 0.5}))[0])
    assert 0.2 < half < 0.35, half
    # What was corrected is recorded in the asset.
    info = stage.GetRootLayer().customLayerData["usdface"]
    assert "MBP: lip gap 4.5" in info["adaptClosure"], info


def test_builtin_blink_closes_the_heads_filled_eyes(builtin_shot) -> None:
    evaluator = FaceEvaluator.from_stage(open_stage(builtin_shot[0]))
    rest, blink = _weights(evaluator, {}), _weights(evaluator, {"blink": 1.0})
    for side in LIDS:
        assert _lid_gap(rest, side) > 0.5  # 6.7 mm open
        assert -0.3 < _lid_gap(blink, side) <= 0.1, side  # the rims meet (the upper one ends 2.3 mm past the lower)


def test_builtin_blink_closes_cut_eye_holes(canonical_head: Path, tmp_path: Path) -> None:
    """With the eyes cut open the built-in's lids do not fit the head's (its transferred blink leaves 8.8 mm):
    the upper-lid rim is taken onto the lower one and the lid above follows it, unfolded."""
    head = _cut(canonical_head, tmp_path / "eyes.obj", EYE_RIGHT, EYE_LEFT, removed=28)
    model = adapt(head, "builtin", MEDIAPIPE_LANDMARKS)
    evaluator = FaceEvaluator.from_stage(open_stage(write_face_asset(model, tmp_path / "eyes.usdc")))
    rest, blink = _weights(evaluator, {}), _weights(evaluator, {"blink": 1.0})
    triangles = read_mesh(head).face_vertex_indices.reshape(-1, 3)

    def normals(points: np.ndarray) -> np.ndarray:
        a, b, c = (points[triangles[:, k]] for k in range(3))
        return np.cross(b - a, c - a)

    turned = np.einsum("ij,ij->i", normals(_skin(rest)), normals(_skin(blink)))
    for side, contour in (("Right", EYE_RIGHT), ("Left", EYE_LEFT)):
        assert _lid_gap(rest, side) > 0.5
        assert -0.05 <= _lid_gap(blink, side) <= 0.01, (side, _lid_gap(blink, side))  # the rims meet (cm)
        upper, lower = contour[1:8], contour[9:]  # paired outer to inner
        gaps = _skin(blink)[list(upper), 1] - _skin(blink)[list(lower), 1]
        assert np.abs(gaps).max() <= 0.1, (side, gaps)  # along the whole rim, within a millimetre
        # No fold: every triangle within 2 cm of the eye keeps its facing, and the lid skin stays above the rim.
        centre = _skin(rest)[list(contour)].mean(axis=0)
        near = np.linalg.norm(_skin(rest)[triangles].mean(axis=1) - centre, axis=1) < 2.0
        assert (turned[near] > 0).all(), (side, int((turned[near] <= 0).sum()))
        lid = LIDS[side][0]
        above = np.flatnonzero((np.abs(_skin(rest)[:, 0] - _skin(rest)[lid, 0]) < 0.4) & (_skin(rest)[:, 1] > _skin(rest)[lid, 1] + 0.1)
                               & (np.linalg.norm(_skin(rest) - _skin(rest)[lid], axis=1) < 1.5))
        assert above.size and (_skin(blink)[above, 1] > _skin(blink)[lid, 1]).all(), side
    assert "blink Left: lid gap" in model.metadata["adaptClosure"]


def test_a_cut_lip_slit_opens_onto_the_teeth(canonical_head: Path, builtin_shot, tmp_path: Path) -> None:
    """The same head with the triangles filling its mouth removed (those on the inner-lip contours only)."""
    head = _cut(canonical_head, tmp_path / "slit.obj", INNER_LIP_UPPER + INNER_LIP_LOWER, removed=18)
    face = tmp_path / "slit.usdc"
    _usdface("face", "adapt", str(head), "--source", "builtin", "--landmarks", str(_landmarks_file(tmp_path / "marks.json")), "-o", str(face))
    assert_stage_valid(face)
    shot, out = tmp_path / "shot", tmp_path / "out"
    _usdface("speak", LINE, "--face", str(face), "-o", str(shot))
    aa = _frames(builtin_shot[2])["AA"]
    frame = int(aa.name.split(".")[-2])
    _usdface("render", str(shot), "-o", str(out), *RENDER, "--frames", str(frame))
    ids = read_exr(next(out.glob("*.exr"))).channels["ID"]
    shipped = read_exr(aa).channels["ID"]
    # The mouth opens onto the source's teeth, tongue and socket: about 320 pixels, against 20 with the mouth filled.
    assert (ids == PART_IDS["teeth"]).sum() > 50 and np.isin(ids, INTERIOR).sum() > 5 * np.isin(shipped, INTERIOR).sum()


def test_ict_shapes_close_the_lips_and_lids_of_the_outside_head(canonical_head: Path, ict_dir: Path, tmp_path: Path) -> None:
    asset = write_face_asset(adapt(canonical_head, "ict", MEDIAPIPE_LANDMARKS, ict_dir=ict_dir), tmp_path / "ict.usdc")
    stage = assert_stage_valid(asset)
    evaluator, probe = FaceEvaluator.from_stage(open_stage(asset)), FaceProbe.from_stage(stage)
    recipes = recipes_for_channels(evaluator.channels)
    rest = _weights(evaluator, {})
    assert float(probe.lip_gap(rest)[0]) > 0.5
    # ICT-FaceKit's MBP presses the lower lip past the upper one (5.1 mm on its own head, 1.2 mm here):
    # adaptation allows the source's own overlap, or none with overlap="none".
    assert -0.3 < float(probe.lip_gap(_weights(evaluator, recipes["MBP"]))[0]) <= 0.05
    assert float(probe.lip_gap(_weights(evaluator, {"jawOpen": 1.0}))[0]) > 3.0
    blink = _weights(evaluator, {"eyeBlink_L": 1.0, "eyeBlink_R": 1.0})
    for side in LIDS:
        assert _lid_gap(rest, side) > 0.5  # 6.8 mm open
        assert -0.3 < _lid_gap(blink, side) <= 0.01, side  # the rims meet (the upper one ends 1.9 mm past the lower: left so)
    strict = adapt(canonical_head, "ict", MEDIAPIPE_LANDMARKS, ict_dir=ict_dir, overlap="none")
    closed = strict.points + sum(weight * _dense(strict, name) for name, weight in recipes["MBP"].items())
    assert -0.05 <= float(strict.lip_gap(closed)) <= 0.05
    assert "MBP (recipe): lip gap -1.1" in strict.metadata["adaptClosure"], strict.metadata["adaptClosure"]


def test_auto_landmarks_find_the_outside_face(canonical_head: Path) -> None:
    pytest.importorskip("dlib", reason="automatic landmarks need dlib (the dlib-bin package)")
    pytest.importorskip("face_recognition_models", reason="automatic landmarks need dlib's 68-point model (face-recognition-models)")
    from usdface.render.landmarks import auto_landmarks

    head = read_mesh(canonical_head)
    found = auto_landmarks(head.points, head.face_vertex_indices.reshape(-1, 3))
    assert set(found) == set(LANDMARK_NAMES)
    errors = {name: 10.0 * float(np.linalg.norm(found[name] - head.points[MEDIAPIPE_LANDMARKS[name]])) for name in found}
    assert np.median(list(errors.values())) < 10.0 and max(errors.values()) < 20.0, errors  # mm
