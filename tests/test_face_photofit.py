"""``usdface face fit-photo``: the ICT-FaceKit identity model fitted to photographs (detected landmarks and outlines).

The error cases run without dlib; the fits need dlib (the ``[detect]``
extra) and the ICT-FaceKit asset from ../shared and skip without them. The
first fit on a machine embeds the landmarks on 21 renders of the model
(about 30-50 s, then cached in the user cache folder).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from usdface.errors import ConfigurationError, FaceModelError, InputFileError
from usdface.face.detect import detect_or_fail
from usdface.face.photofit import INNER, fit_photo
from usdface.face.photofit_camera import axis_angle, rodrigues, turn_y
from usdface.face.photofit_identity import FACE_VERTICES, identity_model
from usdface.face.photofit_outline import Outline, front_outline_problem
from usdface.face.photofit_photo import read_photo
from usdface.render.photofit_embedding import HeadRenderer, landmark_model

HAVE_DLIB = importlib.util.find_spec("dlib") is not None and importlib.util.find_spec("face_recognition_models") is not None
needs_dlib = pytest.mark.skipif(not HAVE_DLIB, reason="fitting photographs needs dlib and its 68-point model (the [detect] extra: dlib-bin, face-recognition-models)")


def _write_png(path: Path, rgb: np.ndarray) -> Path:
    from usdface.render.preview import write_image

    return write_image(path, rgb)


def test_a_missing_photograph_is_an_input_error(tmp_path: Path, run_cli) -> None:
    result = run_cli("face", "fit-photo", str(tmp_path / "nobody.jpg"), "-o", str(tmp_path / "face.usdc"), check=False)
    assert result.returncode == InputFileError.exit_code
    assert "no photograph at" in result.stderr and "nobody.jpg" in result.stderr
    assert not (tmp_path / "face.usdc").exists()


def test_a_corrupt_photograph_is_an_input_error(tmp_path: Path, run_cli) -> None:
    corrupt = tmp_path / "front.jpg"
    corrupt.write_bytes(b"\xff\xd8\xff\xe0 this is not really a JPEG")
    result = run_cli("face", "fit-photo", str(corrupt), "-o", str(tmp_path / "face.usdc"), check=False)
    assert result.returncode == InputFileError.exit_code
    assert "front.jpg" in result.stderr and "Traceback" not in result.stderr
    with pytest.raises(InputFileError):
        read_photo(corrupt)


def test_a_corrupt_profile_is_an_input_error(tmp_path: Path, run_cli) -> None:
    front = _write_png(tmp_path / "front.png", np.full((64, 64, 3), 128, np.uint8))
    profile = tmp_path / "profile.png"
    profile.write_bytes(b"\x89PNG\r\n\x1a\n truncated")
    result = run_cli("face", "fit-photo", str(front), str(profile), "-o", str(tmp_path / "face.usdc"), check=False)
    assert result.returncode == InputFileError.exit_code
    assert "profile.png" in result.stderr


def test_without_the_ict_asset_the_error_says_where_to_point(tmp_path: Path, run_cli, monkeypatch) -> None:
    front = _write_png(tmp_path / "front.png", np.full((64, 64, 3), 128, np.uint8))
    monkeypatch.delenv("USDFACE_ICT_DIR", raising=False)
    result = run_cli("face", "fit-photo", str(front), "-o", str(tmp_path / "face.usdc"), check=False)
    assert result.returncode == ConfigurationError.exit_code
    assert "--ict-dir" in result.stderr
    result = run_cli("face", "fit-photo", str(front), "-o", str(tmp_path / "face.usdc"), "--ict-dir", str(tmp_path), check=False)
    assert result.returncode == InputFileError.exit_code
    assert "generic_neutral_mesh.obj" in result.stderr


def test_unknown_model_and_bad_options_are_refused(tmp_path: Path) -> None:
    image = np.full((64, 64, 3), 128, np.uint8)
    with pytest.raises(FaceModelError, match="model must be one of"):
        fit_photo(image, model="bfm", landmark_model=landmark_model)
    with pytest.raises(FaceModelError, match="outline"):
        fit_photo(image, outline="hair", landmark_model=landmark_model)
    with pytest.raises(FaceModelError, match="field of view"):
        fit_photo(image, fov=0.0, landmark_model=landmark_model)
    with pytest.raises(InputFileError, match="RGB"):
        fit_photo(np.zeros((4, 4)), landmark_model=landmark_model)


def test_rotation_helpers_agree() -> None:
    vector = np.array([0.1, -0.4, 0.25])
    assert np.allclose(axis_angle(rodrigues(vector)), vector)


def test_without_dlib_the_error_names_the_packages(tmp_path: Path, run_cli, ict_dir: Path) -> None:
    """dlib hidden from the interpreter: a configuration error naming the [detect] packages."""
    import os

    blocker = tmp_path / "block"
    blocker.mkdir()
    (blocker / "dlib.py").write_text("raise ImportError('dlib is hidden for this test')\n")
    front = _write_png(tmp_path / "front.png", np.full((64, 64, 3), 128, np.uint8))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(blocker), os.environ.get("PYTHONPATH")])))
    result = run_cli("face", "fit-photo", str(front), "-o", str(tmp_path / "face.usdc"), "--ict-dir", str(ict_dir), check=False, env=env)
    assert result.returncode == ConfigurationError.exit_code, result.stderr
    assert "dlib-bin" in result.stderr


@needs_dlib
def test_a_photograph_without_a_face_is_refused(tmp_path: Path, run_cli, ict_dir: Path) -> None:
    grey = _write_png(tmp_path / "wall.png", np.full((256, 256, 3), 128, np.uint8))
    result = run_cli("face", "fit-photo", str(grey), "-o", str(tmp_path / "face.usdc"), "--ict-dir", str(ict_dir), check=False)
    assert result.returncode == FaceModelError.exit_code
    assert "no face found" in result.stderr


@pytest.fixture(scope="module")
def photographed(ict_dir: Path):
    """A random ICT head (seeded, c ~ N(0, 1)) turned a little, rendered from the front and from its left side."""
    identity = identity_model(ict_dir)
    landmark_model(identity)
    rng = np.random.default_rng(11)
    coefficients = np.clip(rng.normal(0.0, 1.0, identity.size), -2.0, 2.0)
    turn = rodrigues(np.radians([4.0, -6.0, 1.0]))
    truth = identity.head(coefficients)
    renderer = HeadRenderer(ict_dir)
    return identity, truth, renderer.render(truth, turn), renderer.render(truth, turn @ turn_y(90.0))


def _face_rms_mm(points: np.ndarray, truth: np.ndarray) -> float:
    return 10.0 * float(np.sqrt(((points[:FACE_VERTICES] - truth[:FACE_VERTICES]) ** 2).sum(axis=1).mean()))


@needs_dlib
@pytest.mark.slow
def test_a_fit_to_a_front_render_beats_the_mean_head(ict_dir: Path, photographed, tmp_path: Path) -> None:
    from usdface.face import write_face_asset
    from usdface.testing import assert_stage_valid

    identity, truth, front, _ = photographed
    result = fit_photo(front, ict_dir=ict_dir, landmark_model=landmark_model)
    fitted, mean = _face_rms_mm(result.points, truth), _face_rms_mm(identity.neutral, truth)
    assert fitted < 0.8 * mean, (fitted, mean)
    assert result.residuals_px["front_landmarks"] < 4.0 and result.residuals_px["front_outline"] < 2.0, result.residuals_px
    assert len(result.model.targets) == 53
    assert_stage_valid(write_face_asset(result.model, tmp_path / "face.usdc"))


@needs_dlib
@pytest.mark.slow
def test_fit_photo_cli_with_a_profile(ict_dir: Path, photographed, tmp_path: Path, run_cli) -> None:
    from usdface.face.evaluator import FaceEvaluator
    from usdface.usd.layers import open_stage

    identity, truth, front, profile = photographed
    output = tmp_path / "face.usda"
    run_cli("face", "fit-photo", str(_write_png(tmp_path / "front.png", front)), str(_write_png(tmp_path / "side.png", profile)),
            "-o", str(output), "--ict-dir", str(ict_dir))
    rest = FaceEvaluator.from_stage(open_stage(output)).rest_points()
    skin = next(points for name, points in rest.items() if name.endswith("Skin"))
    assert _face_rms_mm(np.asarray(skin, dtype=np.float64), truth) < 0.6 * _face_rms_mm(identity.neutral, truth)


def test_a_photograph_is_read_upright_by_its_exif_orientation(tmp_path: Path) -> None:
    """A camera that stored the picture turned (Orientation 6) gets it back the right way up."""
    import OpenImageIO as oiio

    shown = np.zeros((40, 60, 3), np.uint8)
    shown[:10, :, 0] = 255  # a red band along the top
    stored = np.ascontiguousarray(np.rot90(shown, 1))  # what the sensor wrote: turned 90° anticlockwise
    path = tmp_path / "turned.png"
    spec = oiio.ImageSpec(stored.shape[1], stored.shape[0], 3, oiio.UINT8)
    spec.attribute("Orientation", 6)
    output = oiio.ImageOutput.create(str(path))
    assert output.open(str(path), spec) and output.write_image(stored)
    output.close()
    assert np.array_equal(read_photo(path), shown)


def _portrait(width: int, head_width: int, background: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """A 200-pixel-high image: a grey head (an ellipse ``head_width`` wide) on a plain background, and its 68 'landmarks' (eye corners only matter)."""
    yy, xx = np.mgrid[:200, :width]
    image = np.full((200, width, 3), 30, np.uint8) if background is None else background
    inside = ((xx - width / 2) / (head_width / 2)) ** 2 + ((yy - 100) / 80.0) ** 2 <= 1.0
    image[inside] = (200, 160, 140)
    pixels = np.zeros((68, 2))
    pixels[36], pixels[45] = (width / 2 - 30, 90), (width / 2 + 30, 90)  # outer eye corners, 60 px apart
    return image, pixels


def test_a_front_outline_is_used_only_where_the_head_stands_out() -> None:
    head, marks = _portrait(300, 110)  # 1.8 times the eye span: a head
    assert front_outline_problem(head, Outline.of(head), marks) is None
    wide, marks = _portrait(400, 260)  # hair or background joins it: 4.3 times the eye span
    assert "times as wide as the eyes are apart" in front_outline_problem(wide, Outline.of(wide), marks)
    busy = np.random.default_rng(3).integers(0, 256, (200, 300, 3), dtype=np.uint8)
    busy[:, :, :] = np.where(np.arange(300)[None, :, None] % 40 < 20, busy, 255 - busy)
    touching, marks = _portrait(300, 110, busy)  # a background unlike its own border everywhere
    assert "runs off the image" in front_outline_problem(touching, Outline.of(touching), marks)


@needs_dlib
@pytest.mark.slow
def test_a_real_photograph_with_hair_and_a_busy_background_gives_a_plausible_head(ict_dir: Path, tmp_path: Path) -> None:
    """The NASA portrait scikit-image ships (public domain): its outline is refused, the landmarks fit, the head renders as a face."""
    data = pytest.importorskip("skimage.data", reason="the photograph comes with scikit-image")
    photo = np.ascontiguousarray(data.astronaut()[:, :, :3])
    result = fit_photo(photo, ict_dir=ict_dir, landmark_model=landmark_model)
    assert any("front outline was not used" in note for note in result.notes), result.notes
    assert result.residuals_px["front_landmarks"] < 4.0, result.residuals_px
    assert np.abs(result.coefficients).max() < 3.0, result.coefficients  # within three prior standard deviations
    assert 10.0 < result.cameras[0].fov < 60.0
    # Rendered, the fitted head is a face to the detector, and its points, cast onto the head and seen through the
    # photograph's fitted camera, land where the detector finds them on the photograph.
    renderer = HeadRenderer(ict_dir)
    inner = list(INNER)
    seen = detect_or_fail(renderer.render(result.points), "the render of the fitted head")[inner] + 0.5
    lifted, hit = renderer.lift(seen, result.points)
    detected = detect_or_fail(photo, "the photograph")[inner][hit] + 0.5
    projected = result.cameras[0].project(lifted[hit])
    assert hit.mean() > 0.9
    assert float(np.sqrt(((projected - detected) ** 2).sum(axis=1).mean())) < 6.0
    # Without the prior the coefficients run off to fit the detector's noise: a failed fit is refused, saying why.
    with pytest.raises(FaceModelError, match="beyond the model's range"):
        fit_photo(photo, ict_dir=ict_dir, prior_weight=0.0, landmark_model=landmark_model)
