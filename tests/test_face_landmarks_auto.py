"""``--landmarks auto``: landmarks found by dlib's 68-point detector on Mitsuba renders, lifted onto the head by ray casting."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

pytest.importorskip("dlib", reason="automatic landmarks need dlib (the dlib-bin package)")
pytest.importorskip("face_recognition_models", reason="automatic landmarks need dlib's 68-point model (face-recognition-models)")

from usdface.face import import_ict
from usdface.face.adapt import ict_source
from usdface.face.adapt_quality import compare, remesh_skin
from usdface.face.photofit_landmarks import MULTI_PIE
from usdface.render.landmarks import auto_landmarks
from usdface.testing import assert_stage_valid
from usdface.visemes.names import FD16_VISEMES
from usdface.visemes.recipes import recipes_for_channels

TURN = np.radians(23.0)
#: The head file's frame: Z up, facing -Y, metres, turned 23° about its vertical axis and moved.
TO_FILE = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]) @ np.array(
    [[np.cos(TURN), 0.0, np.sin(TURN)], [0.0, 1.0, 0.0], [-np.sin(TURN), 0.0, np.cos(TURN)]]
)
SHIFT = np.array([0.3, -0.5, 1.2])


@pytest.fixture(scope="module")
def ict_head(ict_dir: Path, tmp_path_factory: pytest.TempPathFactory):
    """ICT identity 3's skin remeshed to a quarter of its triangles, as a Z-up GLB in metres, turned and moved."""
    specific = import_ict(ict_dir, identity=3)
    remeshed = remesh_skin(specific, ("Skin",), keep=0.25)
    path = tmp_path_factory.mktemp("auto") / "head.glb"
    trimesh.Trimesh(remeshed.points @ TO_FILE.T * 0.01 + SHIFT, remeshed.face_vertex_indices.reshape(-1, 3), process=False).export(path)
    return specific, remeshed, path


@pytest.mark.slow
def test_auto_landmarks_lie_near_the_true_ones(ict_dir: Path, ict_head) -> None:
    specific, remeshed, _ = ict_head
    source = ict_source(ict_dir)
    points = remeshed.points @ TO_FILE.T + SHIFT * 100.0  # centimetres, the file's orientation
    found = auto_landmarks(points, remeshed.face_vertex_indices.reshape(-1, 3))
    assert set(found) == set(MULTI_PIE)
    errors = {name: 10.0 * float(np.linalg.norm(found[name] - (specific.points[source.landmarks[name]] @ TO_FILE.T + SHIFT * 100.0)))
              for name in found}
    assert np.median(list(errors.values())) < 5.0, errors  # mm
    assert max(errors.values()) < 15.0, errors


@pytest.mark.slow
def test_adapt_with_auto_landmarks_cli(ict_dir: Path, ict_head, tmp_path: Path, run_cli) -> None:
    """The CLI adapts the head with detected landmarks about as well as with the true ones (pooled lips RMS 0.22 mm)."""
    from usdface.face.adapt import adapt

    specific, remeshed, path = ict_head
    output = tmp_path / "face.usdc"
    run_cli("face", "adapt", str(path), "--source", "ict", "--ict-dir", str(ict_dir), "--landmarks", "auto", "-o", str(output))
    assert_stage_valid(output)
    source = ict_source(ict_dir)
    model = adapt(path, source, auto_landmarks)
    recipes = recipes_for_channels(specific.target_names)
    shapes = {"jawOpen": {"jawOpen": 1.0}, **{name: recipes[name] for name in FD16_VISEMES}}
    mouth = specific.points[[source.landmarks[f"multiPie{number:02d}"] for number in range(48, 68)]]
    errors = compare(model, specific, remeshed.points, remeshed, shapes, mouth)
    assert errors["all"].lips_rms <= 0.5 and errors["all"].face_rms <= 0.5, errors["all"]
    assert errors["jawOpen"].lips_p95 <= 1.5, errors["jawOpen"]


def test_importing_the_face_package_leaves_dlib_alone() -> None:
    code = ("import sys, usdface.face, usdface.face.detect, usdface.face.photofit, usdface.render.landmarks; "
            "print('dlib' in sys.modules, 'mitsuba' in sys.modules)")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.split() == ["False", "False"]
