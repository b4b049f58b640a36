"""Acceptance: review renders of a shot made by ``usdface.speak`` (built-in face, espeak-ng)."""

from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import pytest

import usdface
import usdface.render
from usdface import mitsuba_setup
from usdface.render.exr import read_exr
from usdface.render.pipeline import BASE_CHANNELS
from usdface.render.scene import PART_IDS

VARIANT = "llvm_ad_rgb" if mitsuba_setup.find_libllvm() is not None else "scalar_rgb"
OPTIONS = {"resolution": (128, 128), "spp": 4, "variant": VARIANT, "camera": "front"}
INTERIOR = [PART_IDS[part] for part in ("mouth", "teeth", "tongue")]

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(shutil.which("espeak-ng") is None, reason="espeak-ng not installed"),
    pytest.mark.skipif(shutil.which("ffprobe") is None, reason="ffprobe not installed"),
]


@pytest.fixture(scope="module")
def shot(tmp_path_factory):
    # Without generated blinks and brow raises, only speech moves the face.
    options = usdface.ShotOptions(expressions=False)
    return usdface.speak("Bob, pop up a map.", tmp_path_factory.mktemp("speak") / "bob", options=options)


@pytest.fixture(scope="module")
def rendered(shot, tmp_path_factory):
    return usdface.render(shot, tmp_path_factory.mktemp("frames"), movie=True, contact_sheet=True, **OPTIONS)


def _middle_of_run(visemes: dict[int, str], name: str) -> int:
    """The middle frame of the longest run of frames showing only ``name``."""
    runs: list[list[int]] = []
    for frame in sorted(visemes):
        if visemes[frame] == name:
            if runs and runs[-1][-1] == frame - 1:
                runs[-1].append(frame)
            else:
                runs.append([frame])
    assert runs, f"no frame shows {name}: {visemes}"
    longest = max(runs, key=len)
    return longest[len(longest) // 2]


@pytest.fixture(scope="module")
def closed_and_open(rendered):
    visemes = {frame: read_exr(path).attributes["usdface:visemes"] for frame, path in rendered.exrs.items()}
    return _middle_of_run(visemes, "MBP"), _middle_of_run(visemes, "AA")


def test_exrs_read_back_with_channels_and_metadata(rendered, shot):
    assert rendered.ok and rendered.rendered == rendered.frames and len(rendered.frames) > 10
    for frame in (rendered.frames[0], rendered.frames[-1]):
        image = read_exr(rendered.exrs[frame])
        assert set(BASE_CHANNELS) <= set(image.channels)
        assert image.formats["R"] == "half" and image.formats["Z"] == "float" and image.formats["ID"] == "float"
        attributes = image.attributes
        assert attributes["frame"] == frame and attributes["usdface:shot"] == str(shot.resolve())
        assert attributes["oiio:ColorSpace"] == "lin_rec709_scene" and attributes["usdface:visemes"]
        assert attributes["usdface:faceAsset"].startswith(str(shot.parent.resolve()))


def test_mouth_differs_between_mbp_and_aa_and_the_forehead_does_not(rendered, closed_and_open):
    closed, opened = (read_exr(rendered.exrs[frame]) for frame in closed_and_open)
    for image in (closed, opened):
        assert image.stack(("R", "G", "B"))[image.channels["A"] > 0.99].mean() > 0.03, "not black"
    interior_open = np.isin(opened.channels["ID"], INTERIOR)
    # Coarticulation keeps the lips a little apart on M/B/P; AA shows more of the interior.
    assert interior_open.sum() > np.isin(closed.channels["ID"], INTERIOR).sum() + 5
    rows, columns = np.nonzero(interior_open)
    mouth = np.zeros_like(interior_open)
    mouth[rows.min() : rows.max() + 1, columns.min() : columns.max() + 1] = True
    skin_rows, skin_columns = np.nonzero(closed.channels["ID"] == PART_IDS["skin"])
    top, height = skin_rows.min(), skin_rows.max() - skin_rows.min()
    forehead = np.zeros_like(mouth)
    forehead[top + height // 12 : top + height // 6, skin_columns.min() + 20 : skin_columns.max() - 20] = True
    forehead &= (closed.channels["A"] == 1.0) & (opened.channels["A"] == 1.0)
    assert forehead.sum() > 30 and not (forehead & mouth).any()
    depth_change = np.abs(closed.channels["Z"] - opened.channels["Z"])
    assert depth_change[forehead].mean() < 0.1, "only the AOV pass's jitter within pixels"
    assert depth_change[mouth].mean() > 10 * depth_change[forehead].mean()


def test_movie_has_every_frame_and_the_dialogue(rendered):
    probe = subprocess.run(
        ["ffprobe", "-v", "error", "-count_frames", "-show_entries", "stream=codec_type,nb_read_frames", "-of", "json", str(rendered.movie)],
        capture_output=True, text=True, check=True,
    )
    streams = {s["codec_type"]: s for s in json.loads(probe.stdout)["streams"]}
    assert int(streams["video"]["nb_read_frames"]) == len(rendered.frames)
    assert "audio" in streams
    assert rendered.contact_sheet.is_file()


def test_resume_skips_every_done_frame(shot, rendered):
    again = usdface.render(shot, rendered.out_dir, **OPTIONS)
    assert again.rendered == () and again.skipped == rendered.frames


def test_dask_local_cluster_renders_the_same_images(shot, rendered, closed_and_open, tmp_path):
    distributed = pytest.importorskip("distributed")
    frames = sorted(closed_and_open)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        remote = usdface.render(shot, tmp_path, frames=frames, scheduler=cluster.scheduler_address, **OPTIONS)
    assert remote.ok and remote.rendered == tuple(frames)
    for frame in frames:
        there, here = read_exr(remote.exrs[frame]), read_exr(rendered.exrs[frame])
        assert set(there.channels) == set(here.channels)
        for name in there.channels:
            assert np.allclose(there.channels[name], here.channels[name], atol=2e-3), (frame, name)
