"""NVIDIA's OpenUSD asset validator (``usd-validation-nvidia``, its 49 default rules) on face assets and a shot.

The validator pins a usd-core older than the one usdface uses, so it runs
from a virtual environment of its own, made once under pytest's cache
folder (git-ignored); ``USDFACE_NVIDIA_VALIDATE`` may name an installed
``nvidia_usd_validate`` instead. The test skips, saying why, when neither is
available. Every Warning the validator still reports must be listed, with
its reason, in the "Asset validation" section of ``docs/DESIGN.md``.
"""

from __future__ import annotations

import csv
import os
import re
import subprocess
import venv
from pathlib import Path

import pytest
from pxr import Usd, UsdGeom

import usdface
from usdface.face import builtin_face, import_ict, write_face_asset
from usdface.schema import plugin_path_environment
from usdface.testing import assert_stage_valid

from .conftest import REPO

#: The first run installs the validator from PyPI (later runs use the cached virtual environment).
pytestmark = pytest.mark.network

VALIDATOR_REQUIREMENT = "usd-validation-nvidia[usd]==1.23.0"
COMMAND = "nvidia_usd_validate"


@pytest.fixture(scope="session")
def validator(request) -> Path:
    """The ``nvidia_usd_validate`` command: from the environment, else from a cached virtual environment."""
    named = os.environ.get("USDFACE_NVIDIA_VALIDATE")
    if named:
        if not Path(named).is_file():
            pytest.skip(f"USDFACE_NVIDIA_VALIDATE names {named}, which does not exist")
        return Path(named)
    folder = Path(request.config.cache.mkdir("nvidia-usd-validation"))
    command = folder / "bin" / COMMAND
    stamp = folder / "installed.txt"
    if not (command.is_file() and stamp.is_file() and stamp.read_text() == VALIDATOR_REQUIREMENT):
        venv.EnvBuilder(clear=True, with_pip=True).create(folder)
        result = subprocess.run(
            [str(folder / "bin" / "python"), "-m", "pip", "install", "--quiet", VALIDATOR_REQUIREMENT],
            capture_output=True, text=True, timeout=900,
        )
        if result.returncode != 0 or not command.is_file():
            pytest.skip(f"cannot install {VALIDATOR_REQUIREMENT} into {folder}: {result.stderr.strip()[-400:]}")
        stamp.write_text(VALIDATOR_REQUIREMENT)
    return command


def run_validator(command: Path, asset: Path, tmp_path: Path) -> list[dict[str, str]]:
    """The validator's issues for ``asset`` (rows of its CSV report), with the usdface schema visible to it."""
    report = tmp_path / f"{asset.stem}-validation.csv"
    result = subprocess.run(
        [str(command), "--exit-zero", "--csv-output", str(report), str(asset)],
        capture_output=True, text=True, env=plugin_path_environment(), cwd=asset.parent, timeout=600,
    )
    assert result.returncode == 0 and report.is_file(), f"{COMMAND} did not run on {asset}:\n{result.stdout[-2000:]}\n{result.stderr[-2000:]}"
    with report.open(newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


def accepted_warnings() -> str:
    """The text of the "Asset validation" section of docs/DESIGN.md."""
    text = (REPO / "docs" / "DESIGN.md").read_text(encoding="utf-8")
    match = re.search(r"^## Asset validation\n(.*?)(?=^## |\Z)", text, flags=re.M | re.S)
    assert match, "docs/DESIGN.md has no '## Asset validation' section"
    return match.group(1)


def check_report(rows: list[dict[str, str]], asset: Path) -> None:
    failures = [row for row in rows if row["Severity"] in ("Failure", "Error")]
    assert not failures, f"{asset.name}: " + "; ".join(f"{row['Rule']} at {row['Location']}: {row['Message']}" for row in failures)
    listed = accepted_warnings()
    unlisted = [row for row in rows if row["Severity"] == "Warning" and f"`{row['Rule']}`" not in listed]
    assert not unlisted, f"{asset.name}: warnings not listed in docs/DESIGN.md: " + "; ".join(f"{row['Rule']} at {row['Location']}" for row in unlisted)


def test_builtin_head_passes(validator, tmp_path):
    asset = write_face_asset(builtin_face(2), tmp_path / "builtin.usdc")
    assert_stage_valid(asset)
    check_report(run_validator(validator, asset, tmp_path), asset)


def test_ict_import_passes(validator, ict_dir, tmp_path):
    asset = write_face_asset(import_ict(ict_dir, identity=3), tmp_path / "ict.usdc")
    assert_stage_valid(asset)
    check_report(run_validator(validator, asset, tmp_path), asset)


def test_imported_head_passes(validator, tmp_path):
    """A glTF head with its own shapes (usdface's export of a built-in head: UV seams, normals) imported as an asset."""
    from usdface.face.head_import import import_head
    from usdface.interchange.gltf import export_glb

    head = export_glb(write_face_asset(builtin_face(1), tmp_path / "source.usdc"), tmp_path / "head.glb", animation=False)
    asset = write_face_asset(import_head(head), tmp_path / "imported.usdc")
    assert_stage_valid(asset)
    check_report(run_validator(validator, asset, tmp_path), asset)


def test_shot_passes(validator, tmp_path):
    shot = usdface.speak("Hello there.", tmp_path / "shot")
    assert_stage_valid(shot)
    check_report(run_validator(validator, Path(shot), tmp_path), Path(shot))


def test_the_validator_does_catch_a_bad_asset(validator, tmp_path):
    """A mesh without normals and with subdivision off fails: the checks above can fail."""
    asset = write_face_asset(builtin_face(0), tmp_path / "bare.usdc", normals=False)
    stage = Usd.Stage.Open(str(asset))
    UsdGeom.Mesh(stage.GetPrimAtPath("/Face/Skin")).GetSubdivisionSchemeAttr().Set(UsdGeom.Tokens.none)
    stage.Save()
    rows = run_validator(validator, asset, tmp_path)
    assert any(row["Rule"] == "NormalsExistChecker" and row["Severity"] == "Failure" and "/Face/Skin" in row["Location"] for row in rows)
