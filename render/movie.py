"""Review movies: frame previews encoded with ffmpeg, the shot's dialogue muxed in sync.

Frames are piped to ffmpeg as raw RGB at the stage's frame rate, one per
time code from the first rendered frame to the last (a frame missing in
between holds the previous image), so the movie is frame-accurate. The
dialogue is trimmed or delayed so the sound at movie time ``t`` is the
sound at stage time ``first / fps + t``.
"""

from __future__ import annotations

import datetime
import logging
import math
import os
import shutil
import subprocess
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import numpy as np
import srt

from usdface.errors import ConfigurationError, OutputError
from usdface.fileio import atomic_path

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class AudioClip:
    """A dialogue file placed on the stage's timeline.

    ``start`` is the stage time (seconds) at which the file starts playing
    and ``media_offset`` the position in the file (seconds) played then.
    """

    path: Path
    start: float = 0.0
    media_offset: float = 0.0

    def offset_at(self, stage_seconds: float) -> float:
        """Position in the file playing at ``stage_seconds`` (negative: before it starts).

        >>> AudioClip(Path("a.wav"), start=0.5).offset_at(2.0)
        1.5
        """
        return stage_seconds - self.start + self.media_offset


def frame_rate(fps: float) -> Fraction:
    """``fps`` as the exact rate ffmpeg should use (NTSC rates become n*1000/1001).

    >>> str(frame_rate(24)), str(frame_rate(23.976))
    ('24', '24000/1001')
    """
    if not fps > 0:
        raise OutputError(f"frame rate must be > 0, got {fps}")
    rate = Fraction(fps).limit_denominator(1000)
    ntsc = Fraction(round(fps * 1.001) * 1000, 1001)
    if rate.denominator != 1 and abs(float(ntsc) - fps) < 1e-3:
        return ntsc
    return rate


def ffmpeg_command(
    width: int, height: int, fps: float, frame_count: int, out_path: Path, audio: AudioClip | None, first_seconds: float
) -> list[str]:
    """The ffmpeg command line that reads raw RGB frames on stdin and writes ``out_path``."""
    rate = str(frame_rate(fps))
    command = [
        _ffmpeg(), "-y", "-hide_banner", "-loglevel", "error", "-nostdin",
        "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{width}x{height}", "-framerate", rate, "-i", "pipe:0",
    ]
    audio_filter: list[str] = []
    if audio is not None:
        offset = audio.offset_at(first_seconds)
        if offset > 0:
            command += ["-ss", f"{offset:.6f}"]
        elif offset < 0:
            audio_filter = ["-af", f"adelay={-offset * 1000.0:.3f}:all=1"]
        command += ["-i", str(audio.path), "-map", "0:v:0", "-map", "1:a:0", *audio_filter, "-c:a", "aac", "-b:a", "192k"]
    duration = frame_count / float(frame_rate(fps))
    command += [
        "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2",
        "-c:v", "libx264", "-preset", "veryfast", "-crf", "18", "-pix_fmt", "yuv420p",
        "-r", rate, "-t", f"{duration:.6f}",
        "-movflags", "+faststart", str(out_path),
    ]
    return command


def _ffmpeg() -> str:
    found = shutil.which("ffmpeg")
    if found is None:
        raise ConfigurationError("ffmpeg is not installed (on Debian: apt-get install ffmpeg); it is needed for movies")
    return found


def write_movie(
    frames: Sequence[int],
    frame_image: Callable[[int], np.ndarray],
    out_path: str | os.PathLike[str],
    fps: float,
    audio: AudioClip | None = None,
) -> Path:
    """Encode an MP4 of ``frames`` (uint8 RGB images from ``frame_image``) with ``audio`` in sync."""
    if not frames:
        raise OutputError("no frames for the movie")
    if audio is not None and not audio.path.is_file():
        log.warning("dialogue %s is missing; the movie has no sound", audio.path)
        audio = None
    ordered = sorted(set(frames))
    available = set(ordered)
    first, last = ordered[0], ordered[-1]
    image = frame_image(first)
    height, width = image.shape[:2]
    target = Path(out_path)
    with atomic_path(target) as tmp:
        command = ffmpeg_command(width, height, fps, last - first + 1, tmp, audio, first / fps)
        process = subprocess.Popen(command, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
        stdin, stderr = process.stdin, process.stderr
        if stdin is None or stderr is None:  # never: both were asked for as pipes
            process.kill()
            process.wait()
            raise OutputError(f"ffmpeg started without its input and error pipes; cannot write {target}")
        try:
            for frame in range(first, last + 1):
                if frame != first and frame in available:
                    image = frame_image(frame)
                if image.shape[:2] != (height, width):
                    raise OutputError(f"frame {frame} is {image.shape[1]}x{image.shape[0]}, the movie is {width}x{height}")
                stdin.write(np.ascontiguousarray(image[..., :3], dtype=np.uint8).tobytes())
            stdin.close()
        except BrokenPipeError:
            pass
        except BaseException:
            process.kill()
            process.wait()
            raise
        errors = stderr.read().decode(errors="replace")
        if process.wait() != 0:
            raise OutputError(f"ffmpeg failed to write {target}: {errors.strip()}")
    return target


def label_band(height: int) -> int:
    """Pixel height of the frame label band review movies carry along their bottom edge.

    The same size :func:`usdface.render.preview.draw_label` gives it, so
    burned-in captions can sit above it.

    >>> label_band(72), label_band(240), label_band(1080)
    (15, 36, 42)
    """
    return int(max(10, min(28, height // 10)) * 1.5)


def _movie_height(movie: Path) -> int | None:
    probe = shutil.which("ffprobe")
    if probe is None:
        return None
    done = subprocess.run(
        [probe, "-v", "error", "-select_streams", "v:0", "-show_entries", "stream=height", "-of", "csv=p=0", str(movie)],
        capture_output=True, text=True, check=False,
    )
    try:
        return int(done.stdout.strip().splitlines()[0])
    except (IndexError, ValueError):
        return None


#: libass lays SubRip captions out on a 288-line script, scaled to the movie's height.
_ASS_LINES = 288


def burn_captions(movie: str | os.PathLike[str], srt_text: str, start_seconds: float = 0.0, clear_bottom: int | None = None) -> Path:
    """Burn SubRip captions into ``movie`` (re-encoded in place, sound copied).

    ``srt_text`` is timed on the stage's clock; ``start_seconds`` is the stage
    time of the movie's first frame, so captions line up with the dialogue.
    Captions sit above the bottom ``clear_bottom`` pixels (default: the
    frame label band, :func:`label_band`). Rendered by ffmpeg's
    ``subtitles`` filter (libass).
    """
    target = Path(movie)
    if not target.is_file():
        raise OutputError(f"no movie at {target} to caption")
    shift = datetime.timedelta(seconds=start_seconds)
    shifted = [
        srt.Subtitle(c.index, max(c.start - shift, datetime.timedelta(0)), c.end - shift, c.content)
        for c in srt.parse(srt_text)
        if c.end > shift
    ]
    height = _movie_height(target)
    margin = 18
    if height:
        clear = label_band(height) if clear_bottom is None else clear_bottom
        margin = max(margin, math.ceil((clear + 0.03 * height) * _ASS_LINES / height))
    with tempfile.TemporaryDirectory() as folder, atomic_path(target) as tmp:
        Path(folder, "captions.srt").write_text(srt.compose(shifted), encoding="utf-8")
        style = f"FontName=DejaVu Sans,FontSize=20,Outline=2,MarginV={margin}"
        command = [
            _ffmpeg(), "-y", "-hide_banner", "-loglevel", "error", "-nostdin", "-i", str(target.resolve()),
            "-vf", f"subtitles=captions.srt:force_style='{style}'",
            "-c:v", "libx264", "-preset", "veryfast", "-crf", "18", "-pix_fmt", "yuv420p",
            "-c:a", "copy", "-movflags", "+faststart", str(tmp.resolve()),
        ]
        done = subprocess.run(command, cwd=folder, capture_output=True, text=True, check=False)
        if done.returncode != 0:
            raise OutputError(f"ffmpeg could not burn captions into {target}: {done.stderr.strip()}")
    return target
