"""Captions burned into the review movie (ffmpeg's subtitles filter), timed on the stage's clock."""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest

from usdface.errors import OutputError
from usdface.interchange.captions import Caption, to_srt
from usdface.render.movie import burn_captions, write_movie

pytestmark = pytest.mark.skipif(shutil.which("ffmpeg") is None, reason="ffmpeg is not installed")
WIDTH, HEIGHT, FPS = 320, 180, 24


def _frame_at(movie, seconds: float) -> np.ndarray:
    raw = subprocess.run(
        ["ffmpeg", "-v", "error", "-ss", f"{seconds:.3f}", "-i", str(movie), "-frames:v", "1", "-f", "rawvideo", "-pix_fmt", "rgb24", "pipe:1"],
        capture_output=True, check=True,
    ).stdout
    return np.frombuffer(raw, dtype=np.uint8).reshape(HEIGHT, WIDTH, 3)


def test_captions_appear_in_their_time_and_only_then(tmp_path):
    grey = np.full((HEIGHT, WIDTH, 3), 40, dtype=np.uint8)
    movie = write_movie(list(range(24, 72)), lambda frame: grey, tmp_path / "line.mp4", FPS)  # stage frames 24-71: 1 s to 3 s
    captions = [Caption(1.5, 2.2, "Hello there"), Caption(2.6, 2.9, "Mike")]
    burn_captions(movie, to_srt(captions), start_seconds=24 / FPS)
    lower = slice(HEIGHT // 2, HEIGHT)
    assert _frame_at(movie, 0.8)[lower].max() > 150  # stage 1.8 s: "Hello there" is on screen
    assert _frame_at(movie, 0.2)[lower].max() < 80  # stage 1.2 s: nothing yet
    assert _frame_at(movie, 1.3)[lower].max() < 80  # stage 2.3 s: between captions
    assert _frame_at(movie, 0.8)[: HEIGHT // 3].max() < 80  # captions sit at the bottom


def test_captions_sit_above_the_frame_label(tmp_path):
    from usdface.render.movie import label_band
    from usdface.render.preview import draw_label

    labelled = draw_label(np.full((HEIGHT, WIDTH, 3), 40, dtype=np.uint8), "f0024  EHSZ")
    plain = write_movie(list(range(24)), lambda frame: labelled, tmp_path / "plain.mp4", FPS)
    movie = write_movie(list(range(24)), lambda frame: labelled, tmp_path / "line.mp4", FPS)
    burn_captions(movie, to_srt([Caption(0.0, 1.0, "Bob, pop up a map of the valley.")]))
    changed = np.flatnonzero((np.abs(_frame_at(movie, 0.5).astype(int) - _frame_at(plain, 0.5).astype(int)) > 60).any(axis=(1, 2)))
    assert changed.size > 0  # the caption is there
    assert changed.max() < HEIGHT - label_band(HEIGHT)  # and clear of the label band


def test_burning_into_a_missing_movie_is_an_error(tmp_path):
    with pytest.raises(OutputError, match="no movie"):
        burn_captions(tmp_path / "none.mp4", to_srt([Caption(0, 1, "x")]))


@pytest.mark.slow
def test_render_movie_with_captions(run_cli, tmp_path):
    from usdface import ShotOptions, speak

    shot = speak("Hello world.", tmp_path / "shot", options=ShotOptions(expressions=False))
    out = tmp_path / "render"
    run_cli("render", str(shot), "-o", str(out), "--res", "128x72", "--spp", "1", "--aov-spp", "1", "--frames", "0-8",
            "--movie", "--captions", "--no-denoise")
    movie = next(out.glob("*.mp4"))
    frames = subprocess.run(["ffmpeg", "-v", "error", "-i", str(movie), "-f", "rawvideo", "-pix_fmt", "rgb24", "pipe:1"], capture_output=True, check=True).stdout
    assert len(frames) == 9 * 128 * 72 * 3
    refused = run_cli("render", str(shot), "-o", str(out), "--captions", check=False)
    assert refused.returncode != 0 and "add --movie" in refused.stderr
