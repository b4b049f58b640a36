"""Review outputs without Mitsuba: display transforms, labels, contact sheets and movies (ffmpeg/ffprobe)."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest
import soundfile

from usdface.errors import OutputError, RenderSettingsError
from usdface.render.contact_sheet import GAP, LABEL_BAND, write_contact_sheet
from usdface.render.exr import Channel, read_exr, write_exr
from usdface.render.movie import AudioClip, write_movie
from usdface.render.preview import draw_label, frame_preview, over_backdrop, to_display, write_image

needs_ffmpeg = pytest.mark.skipif(shutil.which("ffmpeg") is None or shutil.which("ffprobe") is None, reason="ffmpeg/ffprobe not installed")


def test_display_transforms():
    ramp = np.linspace(0.0, 4.0, 64, dtype=np.float32)
    linear = np.repeat(ramp[None, :, None], 3, axis=2)
    aces = to_display(linear, "aces")[0, :, 0].astype(int)
    srgb = to_display(linear, "srgb")[0, :, 0].astype(int)
    assert np.all(np.diff(aces) >= 0) and np.all(np.diff(srgb) >= 0)
    assert srgb[-1] == 255 and aces[-1] < 255, "the ACES view rolls highlights off instead of clipping"
    grey = np.full((1, 1, 3), 0.18, dtype=np.float32)
    assert to_display(grey, "srgb")[0, 0, 0] == 118  # sRGB encoding of 18 % grey
    assert 70 <= to_display(grey, "aces")[0, 0, 0] < 118, "the ACES SDR view shows mid grey darker than plain sRGB"
    with pytest.raises(RenderSettingsError):
        to_display(grey, "log")


def test_backdrop_shows_where_alpha_is_zero():
    rgba = np.zeros((2, 2, 4), np.float32)
    rgba[0, 0] = (0.5, 0.25, 0.0, 1.0)
    shown = over_backdrop(rgba, (0.1, 0.2, 0.3))
    assert np.allclose(shown[0, 0], (0.5, 0.25, 0.0)) and np.allclose(shown[1, 1], (0.1, 0.2, 0.3))


def test_labels_draw_text_in_the_bottom_band():
    image = np.full((64, 160, 3), 128, np.uint8)
    labelled = draw_label(image, "f0012  AA")
    assert np.array_equal(labelled[:40], image[:40])
    band = labelled[-20:]
    assert band.max() > 200 and band.min() < 20, "white text on a dark band"


def _frame_exr(path: Path, value: float, visemes: str) -> Path:
    h, w = 48, 64
    rgba = np.zeros((h, w, 4), np.float32)
    rgba[8:40, 16:48] = (value, value * 0.8, value * 0.6, 1.0)
    channels = [Channel(name, "half", rgba[..., i]) for i, name in enumerate("RGBA")]
    return write_exr(path, channels, {"usdface:visemes": visemes})


def test_preview_prefers_the_denoised_beauty(tmp_path):
    path = _frame_exr(tmp_path / "a.exr", 0.5, "")
    plain = frame_preview(read_exr(path), (0.0, 0.0, 0.0))
    channels = [Channel(n, "half", read_exr(path).channels[n]) for n in "RGBA"]
    channels += [Channel(f"denoised.{c}", "half", np.full((48, 64), 0.05, np.float32)) for c in "RGB"]
    denoised = frame_preview(read_exr(write_exr(tmp_path / "b.exr", channels, {})), (0.0, 0.0, 0.0))
    assert plain[20, 30].mean() > denoised[20, 30].mean() + 40


def test_contact_sheet_of_viseme_changes(tmp_path):
    visemes = ["", "MBP", "MBP", "AA", "AA", ""]
    exrs = {frame: _frame_exr(tmp_path / f"s.{frame:04d}.exr", 0.1 * (frame + 1), v) for frame, v in enumerate(visemes)}
    sheet = write_contact_sheet(exrs, tmp_path / "sheet.png", (0.05, 0.05, 0.05), columns=2)
    image = oiio.ImageBuf(str(sheet))
    spec = image.spec()
    # Tiles start at frames 0, 1, 3 and 5 (each change of viseme): 2 columns x 2 rows of 64x48 tiles,
    # each with its label band below it, so the label hides none of the frame.
    assert (spec.width, spec.height) == (2 * 64 + 3 * GAP, 2 * (48 + LABEL_BAND) + 3 * GAP)
    pixels = image.get_pixels(oiio.UINT8)
    tile_bottom = pixels[GAP + 40 : GAP + 48, GAP : GAP + 64]  # backdrop below the frame's square
    assert np.ptp(tile_bottom.reshape(-1, tile_bottom.shape[-1]), axis=0).max() <= 2, "the label does not cover the frame"
    band = pixels[GAP + 48 : GAP + 48 + LABEL_BAND, GAP : GAP + 64]
    assert band.max() > 200 and np.median(band) < 20, "white text on a dark band"
    picked = write_contact_sheet(exrs, tmp_path / "picked.jpg", (0.05, 0.05, 0.05), frames=[2], columns=4)
    assert oiio.ImageBuf(str(picked)).spec().width == 64 + 2 * GAP
    with pytest.raises(OutputError):
        write_contact_sheet(exrs, tmp_path / "x.png", (0, 0, 0), frames=[9])
    with pytest.raises(OutputError):
        write_image(tmp_path / "x.tif", np.zeros((2, 2, 3), np.uint8))


def _probe(path: Path) -> dict:
    result = subprocess.run(
        ["ffprobe", "-v", "error", "-count_frames", "-show_entries", "stream=codec_type,nb_read_frames,r_frame_rate", "-of", "json", str(path)],
        capture_output=True, text=True, check=True,
    )
    return {stream["codec_type"]: stream for stream in json.loads(result.stdout)["streams"]}


def _click_time(movie: Path, rate: int = 16000) -> float:
    """When the loudest sample of the movie's sound plays, in seconds."""
    pcm = subprocess.run(
        ["ffmpeg", "-v", "error", "-i", str(movie), "-vn", "-ac", "1", "-ar", str(rate), "-f", "f32le", "-"],
        capture_output=True, check=True,
    ).stdout
    samples = np.frombuffer(pcm, dtype=np.float32)
    return float(np.argmax(np.abs(samples))) / rate


def _click_wav(path: Path, at: float, length: float = 1.5, rate: int = 16000) -> Path:
    sound = np.zeros(int(length * rate), np.float32)
    start = int(at * rate)
    sound[start : start + 80] = np.hanning(80).astype(np.float32) * 0.9
    soundfile.write(str(path), sound, rate)
    return path


@needs_ffmpeg
def test_movie_is_frame_accurate_with_the_dialogue_in_sync(tmp_path):
    wav = _click_wav(tmp_path / "click.wav", at=0.5)
    frames = list(range(6, 30))  # stage 0.25 s .. 1.25 s at 24 fps
    shown: list[int] = []

    def image(frame: int) -> np.ndarray:
        shown.append(frame)
        return np.full((31, 45, 3), frame * 8 % 256, np.uint8)  # odd size: padded to even

    movie = write_movie(frames[:10] + frames[12:], image, tmp_path / "m.mp4", 24, AudioClip(wav))
    streams = _probe(movie)
    assert int(streams["video"]["nb_read_frames"]) == 24, "a missing frame is held, so timing stays exact"
    assert streams["video"]["r_frame_rate"] == "24/1"
    assert "audio" in streams
    assert 16 not in shown and 17 not in shown
    assert _click_time(movie) == pytest.approx(0.5 - 6 / 24, abs=0.006)
    # Dialogue starting later on the stage is delayed in the movie.
    late = write_movie(list(range(0, 30)), image, tmp_path / "late.mp4", 24, AudioClip(wav, start=0.2))
    assert _click_time(late) == pytest.approx(0.7, abs=0.006)


@needs_ffmpeg
def test_movie_without_sound_and_bad_input(tmp_path):
    movie = write_movie([0, 1, 2], lambda f: np.zeros((16, 16, 3), np.uint8), tmp_path / "silent.mp4", 25, AudioClip(tmp_path / "gone.wav"))
    assert set(_probe(movie)) == {"video"}
    with pytest.raises(OutputError):
        write_movie([], lambda f: np.zeros((16, 16, 3), np.uint8), tmp_path / "none.mp4", 25)
    sizes = {0: (16, 16), 1: (8, 8)}
    with pytest.raises(OutputError):
        write_movie([0, 1], lambda f: np.zeros((*sizes[f], 3), np.uint8), tmp_path / "mixed.mp4", 25)
    assert not (tmp_path / "mixed.mp4").exists() and not (tmp_path / "none.mp4").exists()
