"""Live Link Face CSV: the 52 ARKit blend-shape curves per frame with a timecode.

The layout is the one Epic's Live Link Face app records: a header
``Timecode,BlendShapeCount,EyeBlinkLeft,...,TongueOut,HeadYaw,...,RightEyeRoll``
(the 52 ARKit curves in ARKit's order, then 9 head and eye rotations) and one
row per frame, ``Timecode`` as ``HH:MM:SS:FF.mmm`` (frame and sub-frame at
the timecode rate), ``BlendShapeCount`` 61.

Export writes the shot's baked weights when the face is ARKit-named (Apple's
or ICT-FaceKit's ``_L``/``_R`` spelling; a curve ARKit keeps whole, such as
``CheekPuff``, is the mean of a face's left and right halves). For any other
face (the built-in head, a face with viseme shapes) the shot's composed track
is baked onto the 52 ARKit curves through the ARKit recipes, as it would be
on an ARKit face, so a line animated on any head drives a MetaHuman. One row
per shot frame from timecode 00:00:00:00, rotations 0. Import reads the curves
(rotations are ignored) and :func:`apply_to_shot` resamples them at the
shot's frames into ``livelink.usdc`` (``/Shot/Face/Anim``), an animation
layer that the shot's ``edits.usda`` sublayers, so it overrides the baked
weights until that sublayer is removed.
"""

from __future__ import annotations

import csv
import io
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pxr import Usd

from ..errors import InputFileError, StageError
from ..textfile import read_text_file
from ..usd.bake import articulation_curve, compute_weights, face_channels, write_anim_layer
from ..usd.baked_weights import read_baked_weights
from ..usd.edits import ShotEditor
from ..usd.shot import ShotPaths, frame_count, open_shot
from ..usd.track_prims import read_track
from ..visemes.recipes import arkit_name

ROTATIONS = ("HeadYaw", "HeadPitch", "HeadRoll", "LeftEyeYaw", "LeftEyePitch", "LeftEyeRoll", "RightEyeYaw", "RightEyePitch", "RightEyeRoll")
TIMECODE = re.compile(r"^(\d+):(\d\d):(\d\d)[:;.](\d+)(?:\.(\d+))?$")
TIMECODE_RATES = (24, 25, 30, 48, 50, 60)
#: Live Link Face records at 60 frames per second.
DEFAULT_RATE = 60
LAYER_NAME = "livelink.usdc"
#: A face is ARKit-named when at least this many of the 52 curves find a channel.
MIN_ARKIT_CURVES = 40


#: The 52 curves in the order Live Link Face writes them (ARKit's ``ARFaceAnchor.BlendShapeLocation`` order).
CURVES = (
    "EyeBlinkLeft", "EyeLookDownLeft", "EyeLookInLeft", "EyeLookOutLeft", "EyeLookUpLeft", "EyeSquintLeft", "EyeWideLeft",
    "EyeBlinkRight", "EyeLookDownRight", "EyeLookInRight", "EyeLookOutRight", "EyeLookUpRight", "EyeSquintRight", "EyeWideRight",
    "JawForward", "JawRight", "JawLeft", "JawOpen", "MouthClose", "MouthFunnel", "MouthPucker", "MouthRight", "MouthLeft",
    "MouthSmileLeft", "MouthSmileRight", "MouthFrownLeft", "MouthFrownRight", "MouthDimpleLeft", "MouthDimpleRight",
    "MouthStretchLeft", "MouthStretchRight", "MouthRollLower", "MouthRollUpper", "MouthShrugLower", "MouthShrugUpper",
    "MouthPressLeft", "MouthPressRight", "MouthLowerDownLeft", "MouthLowerDownRight", "MouthUpperUpLeft", "MouthUpperUpRight",
    "BrowDownLeft", "BrowDownRight", "BrowInnerUp", "BrowOuterUpLeft", "BrowOuterUpRight", "CheekPuff", "CheekSquintLeft",
    "CheekSquintRight", "NoseSneerLeft", "NoseSneerRight", "TongueOut",
)


def arkit_curve(curve: str) -> str:
    """The ARKit shape name of a Live Link curve (``JawOpen`` -> ``jawOpen``)."""
    return curve[0].lower() + curve[1:]


#: The 52 ARKit shape names (Apple's spelling) in the order of ``CURVES``.
ARKIT_CHANNELS = tuple(arkit_curve(curve) for curve in CURVES)


@dataclass(frozen=True)
class ImportedAnimation:
    """Curves read from a capture: ``weights[f, c]`` of curve ``names[c]`` at ``times[f]`` seconds."""

    format: str
    times: np.ndarray
    names: tuple[str, ...]  # ARKit names, Apple's spelling (``jawOpen``)
    weights: np.ndarray


def _column_sources(channels: tuple[str, ...]) -> list[list[int]]:
    """For each ARKit curve, the face channels that give it (one, or a left and right half)."""
    canonical = [arkit_name(c) for c in channels]
    sources = []
    for name in map(arkit_curve, CURVES):
        exact = [i for i, c in enumerate(canonical) if c == name]
        halves = [i for i, c in enumerate(canonical) if c in (f"{name}Left", f"{name}Right")]
        sources.append(exact or halves)
    return sources


def to_csv(channels: tuple[str, ...], weights: np.ndarray, fps: int) -> str:
    """The capture CSV of (frames x channels) weights at ``fps``."""
    sources = _column_sources(channels)
    if sum(bool(s) for s in sources) < MIN_ARKIT_CURVES:
        raise StageError(
            f"the face is not ARKit-named: only {sum(bool(s) for s in sources)} of the 52 ARKit curves have a blend shape"
        )
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["Timecode", "BlendShapeCount", *CURVES, *ROTATIONS])
    columns = np.zeros((weights.shape[0], len(sources)), dtype=np.float64)
    for number, source in enumerate(sources):
        if source:
            columns[:, number] = weights[:, source].mean(axis=1)
    for frame, row in enumerate(columns):
        seconds, frames = divmod(frame, fps)
        minutes, seconds = divmod(seconds, 60)
        hours, minutes = divmod(minutes, 60)
        timecode = f"{hours:02d}:{minutes:02d}:{seconds:02d}:{frames:02d}.000"
        writer.writerow([timecode, len(sources) + len(ROTATIONS), *(f"{v:.6g}" for v in row), *(["0"] * len(ROTATIONS))])
    return buffer.getvalue()


def is_arkit_named(channels: tuple[str, ...]) -> bool:
    """Whether at least ``MIN_ARKIT_CURVES`` of the 52 curves find a channel of the face."""
    return sum(bool(source) for source in _column_sources(channels)) >= MIN_ARKIT_CURVES


def export_csv(shot: Path) -> bytes:
    """The registry's exporter: the baked weights of an ARKit-named face, else the track baked onto the ARKit curves."""
    paths = ShotPaths.of(shot)
    stage = open_shot(paths.shot)
    fps = int(round(stage.GetTimeCodesPerSecond()))
    if not is_arkit_named(face_channels(stage)):
        return to_csv(ARKIT_CHANNELS, _track_on_arkit_curves(stage, paths), fps).encode()
    baked = read_baked_weights(stage)
    return to_csv(baked.channels, baked.weights.astype(np.float64), fps).encode()


def _track_on_arkit_curves(stage: Usd.Stage, paths: ShotPaths) -> np.ndarray:
    """(frames x 52) weights of the shot's composed track on a face with exactly the ARKit shapes."""
    composed = read_track(stage, generated_layer=str(paths.track.resolve()))
    fps = stage.GetTimeCodesPerSecond()
    frames = frame_count(composed.info.duration, fps)
    articulation = articulation_curve(composed, paths.folder, fps, frames)
    return compute_weights(composed, ARKIT_CHANNELS, fps, frames, articulation).astype(np.float64)


def _timecodes(values: list[str], path: Path, default_rate: int) -> np.ndarray:
    """Seconds from the first row; the rate is the frame count of a second the clip completes, else ``default_rate``."""
    parsed = []
    for number, value in enumerate(values, 2):
        match = TIMECODE.match(value.strip())
        if not match:
            raise InputFileError(f"{path}:{number}: {value!r} is not a timecode HH:MM:SS:FF[.mmm]")
        hours, minutes, seconds, frames = (int(g) for g in match.groups()[:4])
        fraction = float(f"0.{match.group(5)}") if match.group(5) else 0.0
        parsed.append((hours * 3600 + minutes * 60 + seconds, frames + fraction))
    last_frames = [a[1] for a, b in zip(parsed, parsed[1:]) if b[0] > a[0]]
    top = max(frames for _, frames in parsed)
    rate = next((r for r in TIMECODE_RATES if r > max(last_frames)), None) if last_frames else default_rate
    if rate is None or top >= rate:
        raise InputFileError(f"{path}: timecode frame numbers reach {top:g}, more than a {rate or TIMECODE_RATES[-1]} fps timecode has")
    times = np.array([whole + frames / rate for whole, frames in parsed])
    return times - times[0]


def read_csv(path: Path, default_rate: int = DEFAULT_RATE) -> ImportedAnimation:
    """The ARKit curves of a Live Link Face CSV (times from 0 at the first row).

    The timecode rate is read from the clip where it completes a second;
    a clip shorter than that is taken at ``default_rate``.
    """
    try:
        rows = list(csv.reader(read_text_file(path).splitlines()))
    except (csv.Error, UnicodeDecodeError) as exc:
        raise InputFileError(f"{path} is not a CSV file: {exc}") from None
    if len(rows) < 2 or not rows[0] or rows[0][0].strip().lower() != "timecode":
        raise InputFileError(f"{path} is not a Live Link Face CSV (needs a Timecode column and at least one row)")
    header = [name.strip().lower() for name in rows[0]]
    columns = {name: header.index(name.lower()) for name in CURVES if name.lower() in header}
    if len(columns) < MIN_ARKIT_CURVES:
        raise InputFileError(f"{path} has {len(columns)} of the 52 ARKit curve columns")
    body = [row for row in rows[1:] if row and any(cell.strip() for cell in row)]
    try:
        weights = np.array([[float(row[columns[name]]) for name in columns] for row in body], dtype=np.float64)
    except (ValueError, IndexError) as exc:
        raise InputFileError(f"{path}: a curve value is missing or not a number ({exc})") from None
    times = _timecodes([row[0] for row in body], path, default_rate)
    if np.any(np.diff(times) < 0):
        raise InputFileError(f"{path}: timecodes go backwards")
    names = tuple(map(arkit_curve, columns))
    return ImportedAnimation("livelink", times, names, np.clip(weights, 0.0, 1.0))


def apply_to_shot(animation: ImportedAnimation, shot: str | Path) -> Path:
    """Resample ``animation`` at the shot's frames into ``livelink.usdc`` and sublayer it from ``edits.usda``."""
    paths = ShotPaths.of(shot)
    stage = open_shot(paths.shot)
    fps = stage.GetTimeCodesPerSecond()
    duration = read_track(stage).info.duration
    frames = frame_count(duration, fps)
    channels = face_channels(stage)
    sources = _column_sources(channels)
    curve = {name: number for number, name in enumerate(animation.names)}
    times = np.arange(frames) / fps
    weights = np.zeros((frames, len(channels)), dtype=np.float32)
    found = 0
    for column, name in enumerate(map(arkit_curve, CURVES)):
        if name not in curve:
            continue
        values = np.interp(times, animation.times, animation.weights[:, curve[name]])
        for channel in sources[column]:
            weights[:, channel] = values
            found += 1
    if found == 0:
        raise StageError(f"the face of {paths.shot} has no ARKit-named blend shapes for the captured curves")
    layer_path = paths.folder / LAYER_NAME
    write_anim_layer(layer_path, channels, weights, fps)
    entry = f"./{LAYER_NAME}"
    editor = ShotEditor(paths.shot)  # the edit lock and version check guard the person's layer
    if entry not in list(editor.layer.subLayerPaths):
        editor.layer.subLayerPaths.insert(0, entry)
        editor.save()
    return layer_path
