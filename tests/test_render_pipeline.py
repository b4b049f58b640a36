"""End-to-end review renders of a small shot stage: EXRs, metadata, resume, retries, Dask, movie, CLI."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import usdface.render
from usdface import mitsuba_setup
from usdface.errors import RenderSettingsError, StageError
from usdface.render.exr import read_exr
from usdface.render.pipeline import BASE_CHANNELS, DENOISED_CHANNELS
from usdface.render.scene import PART_IDS

from .test_render_support import FPS, ShotPlan, write_shot

SIZE = 128
SPP = 4
VARIANT = "llvm_ad_rgb" if mitsuba_setup.find_libllvm() is not None else "scalar_rgb"
PLAN = ShotPlan()
OPTIONS = {"resolution": (SIZE, SIZE), "spp": SPP, "variant": VARIANT, "camera": "front"}


@pytest.fixture(scope="module")
def shot(tmp_path_factory) -> Path:
    return write_shot(tmp_path_factory.mktemp("render") / "line01", PLAN)


@pytest.fixture(scope="module")
def rendered(shot, tmp_path_factory):
    out = tmp_path_factory.mktemp("out")
    result = usdface.render(shot, out, movie=True, contact_sheet=True, previews=True, **OPTIONS)
    return result


def test_every_frame_has_an_exr_with_the_expected_channels(rendered):
    assert rendered.ok and rendered.rendered == tuple(range(PLAN.frames)) and rendered.skipped == ()
    assert sorted(path.name for path in rendered.exrs.values()) == [f"line01.{f:04d}.exr" for f in range(PLAN.frames)]
    image = read_exr(rendered.exrs[0])
    expected = set(BASE_CHANNELS) | (set(DENOISED_CHANNELS) if image.attributes["usdface:denoised"] else set())
    assert set(image.channels) == expected
    for name, pixel_format in image.formats.items():
        assert pixel_format == ("float" if name in ("Z", "ID") else "half"), name
    assert set(np.unique(image.channels["ID"])) <= {0, PART_IDS["skin"], PART_IDS["teeth"]}


def test_headers_carry_the_frame_metadata(rendered, shot):
    for frame in (0, 5):
        attributes = read_exr(rendered.exrs[frame]).attributes
        assert attributes["frame"] == frame and attributes["usdface:timeCode"] == frame
        assert tuple(attributes["FramesPerSecond"]) == (FPS, 1)
        assert attributes["usdface:visemes"] == ("MBP" if frame in PLAN.closed else "AA"), "the dropped N marker is not shown"
        assert attributes["oiio:ColorSpace"] == "lin_rec709_scene"
        assert attributes["usdface:camera"] == "front"
        assert attributes["usdface:shot"] == str(shot.resolve())
        assert attributes["usdface:faceAsset"].endswith("face.usda")
        assert attributes["usdface:renderer"].startswith("Mitsuba 3.") and VARIANT in attributes["usdface:renderer"]
        assert "smpte:TimeCode" in attributes and attributes["compression"] == "zip"


def test_the_contact_sheet_defaults_to_the_mouth_close_up(shot, tmp_path):
    result = usdface.render(shot, tmp_path / "out", frames=[0], resolution=(32, 24), spp=1, variant=VARIANT, contact_sheet=True, denoise=False)
    assert result.ok and result.contact_sheet.is_file()
    assert read_exr(result.exrs[0]).attributes["usdface:camera"] == "mouth"
    plain = usdface.render(shot, tmp_path / "plain", frames=[0], resolution=(32, 24), spp=1, variant=VARIANT, denoise=False)
    assert read_exr(plain.exrs[0]).attributes["usdface:camera"] == "front"


def _regions(alpha: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Image masks of the forehead (top fifth of the head) and the mouth (its lower third, centre half)."""
    rows, columns = np.nonzero(alpha > 0.5)
    top, bottom, left, right = rows.min(), rows.max(), columns.min(), columns.max()
    height, width = bottom - top, right - left
    forehead = np.zeros_like(alpha, dtype=bool)
    forehead[top + height // 10 : top + height // 4, left + width // 3 : right - width // 3] = True
    mouth = np.zeros_like(alpha, dtype=bool)
    mouth[top + int(height * 0.6) : top + int(height * 0.85), left + width // 4 : right - width // 4] = True
    return forehead, mouth


def test_mouth_differs_between_closed_and_open_frames_and_the_forehead_does_not(rendered):
    closed = read_exr(rendered.exrs[PLAN.closed[1]])
    opened = read_exr(rendered.exrs[PLAN.open[1]])
    beauty_closed = closed.stack(("R", "G", "B"))
    beauty_open = opened.stack(("R", "G", "B"))
    assert beauty_closed[closed.channels["A"] > 0.99].mean() > 0.03, "not black"
    forehead, mouth = _regions(closed.channels["A"])
    depth_change = np.abs(closed.channels["Z"] - opened.channels["Z"])
    assert depth_change[forehead].mean() < 0.1, "only the AOV pass's jitter within pixels"
    assert depth_change[mouth].mean() > 10 * max(depth_change[forehead].mean(), 1e-3)
    # The beauty too, region means (each frame has its own sampling noise).
    forehead_shift = np.abs(beauty_closed[forehead].mean(axis=0) - beauty_open[forehead].mean(axis=0)).max()
    mouth_shift = np.abs(beauty_closed[mouth] - beauty_open[mouth]).mean()
    assert mouth_shift > 3 * forehead_shift


@pytest.mark.skipif(shutil.which("ffprobe") is None, reason="ffprobe not installed")
def test_review_outputs(rendered):
    assert rendered.contact_sheet.is_file() and rendered.movie.is_file()
    assert sorted(rendered.previews) == list(range(PLAN.frames))
    probe = subprocess.run(
        ["ffprobe", "-v", "error", "-count_frames", "-show_entries", "stream=codec_type,nb_read_frames", "-of", "json", str(rendered.movie)],
        capture_output=True, text=True, check=True,
    )
    streams = {s["codec_type"]: s for s in json.loads(probe.stdout)["streams"]}
    assert int(streams["video"]["nb_read_frames"]) == PLAN.frames
    assert "audio" in streams


def test_resume_skips_done_frames_and_redoes_broken_ones(shot, tmp_path):
    first = usdface.render(shot, tmp_path, frames="0-2", denoise=False, **OPTIONS)
    assert first.rendered == (0, 1, 2)
    stamps = {f: p.stat().st_mtime_ns for f, p in first.exrs.items()}
    broken = first.exrs[1]
    broken.write_bytes(broken.read_bytes()[:200])
    again = usdface.render(shot, tmp_path, frames="0-3", denoise=False, **OPTIONS)
    assert again.skipped == (0, 2) and again.rendered == (1, 3)
    assert again.exrs[0].stat().st_mtime_ns == stamps[0]
    assert read_exr(again.exrs[1]).attributes["frame"] == 1
    forced = usdface.render(shot, tmp_path, frames="0", force=True, denoise=False, **OPTIONS)
    assert forced.rendered == (0,) and forced.skipped == ()


def test_a_failing_frame_is_retried_and_reported_while_the_others_finish(shot, tmp_path):
    blocker = tmp_path / "line01.0002.exr"
    blocker.mkdir()  # the finished file cannot replace a folder
    (blocker / "keep").write_text("not an exr")
    result = usdface.render(shot, tmp_path, frames="1-3", denoise=False, retries=1, **OPTIONS)
    assert not result.ok and result.rendered == (1, 3)
    (failure,) = result.failures
    assert failure.frame == 2 and failure.attempts == 2 and failure.error
    assert (blocker / "keep").read_text() == "not an exr"
    assert sorted(result.exrs) == [1, 3]


def test_bad_requests_are_typed_errors(shot, tmp_path):
    with pytest.raises(RenderSettingsError):
        usdface.render(shot, tmp_path, frames="5-50", **OPTIONS)
    with pytest.raises(RenderSettingsError):
        usdface.render(shot, tmp_path, **{**OPTIONS, "camera": "side"})
    with pytest.raises(RenderSettingsError):
        usdface.render(shot, tmp_path, resolution=(0, 10), variant=VARIANT)
    with pytest.raises(StageError):
        usdface.render(tmp_path / "missing.usda", tmp_path, **OPTIONS)
    assert list(tmp_path.iterdir()) == []


def test_two_local_workers_render_the_same_pixels(shot, rendered, tmp_path):
    result = usdface.render(shot, tmp_path, frames="0-3", workers=2, **OPTIONS)
    assert result.ok and result.rendered == (0, 1, 2, 3)
    for frame in result.rendered:
        here, there = read_exr(result.exrs[frame]), read_exr(rendered.exrs[frame])
        for name in ("R", "G", "B", "A", "Z", "ID"):
            assert np.allclose(here.channels[name], there.channels[name], atol=2e-3), (frame, name)


@pytest.mark.slow
def test_cli_renders_and_reports_errors(shot, tmp_path, run_cli):
    out = tmp_path / "cli"
    result = run_cli("render", str(shot), "-o", str(out), "--frames", "0-1", "--res", "64x48", "--spp", "2", "--variant", VARIANT, "--no-denoise")
    assert "rendered 2 frame(s)" in result.stdout
    image = read_exr(out / "line01.0001.exr")
    assert image.channels["R"].shape == (48, 64) and "denoised.R" not in image.channels
    again = run_cli("render", str(shot), "-o", str(out), "--frames", "0-1", "--res", "64x48", "--spp", "2", "--variant", VARIANT, "--no-denoise")
    assert "skipped 2 already done" in again.stdout
    bad = run_cli("render", str(shot), "-o", str(out), "--res", "64by48", check=False)
    assert bad.returncode == 64 and "resolution must look like" in bad.stderr and "Traceback" not in bad.stderr
