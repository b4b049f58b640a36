"""Baking the composed viseme track into blend-shape weights (``anim.usdc``).

The composed markers (a person's edits applied) are checked, turned into
per-frame viseme weights by the track's interpolator, mapped onto the face's
blend-shape channels (directly, through fd16 representatives, or through
ARKit recipes), the expression keys are added on top, and the result is
written as time samples of ``/Shot/Face/Anim.blendShapeWeights`` in
``anim.usdc``. Nothing is written when the track is invalid.
"""

from __future__ import annotations

import logging
import math
import os
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from pxr import Sdf, Usd

from ..errors import EditError, OverlapError, VisemeSetError
from ..expressions import expression_weights
from ..fileio import remove_stale_temporaries
from ..interpolation import viseme_weights
from ..visemes import viseme_set
from ..visemes.drive import drive_matrix
from ..visemes.markers import VisemeMarker
from ..visemes.recipes import arkit_name, recipes_for_channels, viseme_recipes
from . import names
from .layers import save_layer
from .shot import ANIM_PRIM, FACE_PRIM, ShotPaths, frame_count, open_shot
from .timesamples import write_float_array_samples
from .track_prims import ComposedTrack, as_stored, read_track

if TYPE_CHECKING:
    from ..speech.audio import Audio

log = logging.getLogger(__name__)

# Quiet speech still articulates: loudness scales articulation between this floor and 1.
ARTICULATION_FLOOR = 0.6
OVERLAP_TOLERANCE = 1e-6
# Markers and keys may end this far past the line's last sample (rounding of generated times).
RANGE_TOLERANCE = 1e-3
# Audio files whose loudness envelope is kept in memory (one shot per studio; a batch bakes each shot once).
LOUDNESS_CACHE_FILES = 4
# anim.usdc layers kept in memory for writing again (the studio's shots; a batch writes each once).
ANIM_CACHE_FILES = 2


@dataclass(frozen=True)
class BakeResult:
    """What a bake wrote."""

    anim: Path
    channels: tuple[str, ...]
    frames: int
    fps: float
    weights: np.ndarray  # (frames, channels)
    composed: ComposedTrack  # the track it baked, so a caller can show it without reading the stage again


def face_channels(stage: Usd.Stage, face: Sdf.Path = FACE_PRIM) -> tuple[str, ...]:
    """The blend-shape names of every bound mesh under ``face``, first-seen order."""
    channels: dict[str, None] = {}
    binding = names.schema_type(names.BINDING_API)
    for prim in Usd.PrimRange(stage.GetPrimAtPath(face)):
        if prim.HasAPI(binding):
            for name in prim.GetAttribute(names.SKEL_BLEND_SHAPES).Get() or ():
                channels.setdefault(str(name), None)
    return tuple(channels)


def check_markers(composed: ComposedTrack) -> list[VisemeMarker]:
    """The markers to bake (active, not dropped) in time order, or a clear error.

    Raises :class:`EditError` for times that are not finite, negative or
    outside the line (``0`` to the track's ``duration``), for overlaps and
    for expression keys outside the line, naming the markers and the layers
    that edited them, and :class:`VisemeSetError` for visemes the track's
    set does not have.
    """
    known = set(viseme_set(composed.info.viseme_set).visemes)
    edited = {c.marker.name: c.edited_in for c in composed.markers}
    length = composed.info.duration

    def described(marker: VisemeMarker) -> str:
        layers = edited.get(marker.name)
        return f"{marker.name} (edited in {', '.join(Path(layer).name for layer in layers)})" if layers else marker.name

    baked = []
    for marker in composed.active_markers():
        if marker.viseme not in known:
            raise VisemeSetError(
                f"marker {described(marker)} shows viseme {marker.viseme!r}, which set "
                f"{composed.info.viseme_set} does not have (known: {', '.join(sorted(known))})"
            )
        _check_span(f"marker {described(marker)}", marker.start, marker.duration, length)
        if not 0.0 <= marker.intensity <= 1.0:
            raise EditError(f"marker {described(marker)} has intensity {marker.intensity:g}; it must be within 0..1")
        if marker.takes_room:
            baked.append(marker)
    for earlier, later in zip(baked, baked[1:]):
        if later.start < earlier.start + earlier.duration - OVERLAP_TOLERANCE:
            raise OverlapError(
                f"markers {described(earlier)} and {described(later)} overlap: {earlier.name} runs to "
                f"{earlier.start + earlier.duration:.3f} s, {later.name} starts at {later.start:.3f} s; "
                "retime or delete one of them, or trim the neighbours"
            )
    for key in composed.expressions:
        _check_span(f"expression key {key.name}", key.start, key.duration, length)
        if not 0.0 <= key.weight <= 1.0 or not math.isfinite(key.ramp) or key.ramp < 0:
            raise EditError(f"expression key {key.name} needs a weight within 0..1 and a ramp >= 0 s; got {key.weight:g}, {key.ramp:g}")
    return baked


def _check_span(what: str, start: float, duration: float, length: float) -> None:
    """Refuse a start/duration that is not finite, negative, or reaches past the line."""
    if not (math.isfinite(start) and math.isfinite(duration)) or start < 0 or duration < 0:
        raise EditError(f"{what} has start {start:g} s and duration {duration:g} s; both must be finite and >= 0")
    if start + duration > length + RANGE_TOLERANCE:
        raise EditError(
            f"{what} runs from {start:.3f} s to {start + duration:.3f} s, past the end of the line at "
            f"{length:.3f} s; times must stay within 0..{length:.3f} s"
        )


def expression_drive(expressions: Sequence[str], channels: Sequence[str]) -> np.ndarray:
    """(expressions x channels): an expression drives its own channel, else its ARKit recipe."""
    matrix = np.zeros((len(expressions), len(channels)), dtype=np.float32)
    index = {name: i for i, name in enumerate(channels)}
    recipes = recipes_for_channels(channels)
    for row, expression in enumerate(expressions):
        if expression in index:
            matrix[row, index[expression]] = 1.0
        elif recipes.get(expression):
            for channel, weight in recipes[expression].items():
                matrix[row, index[channel]] = weight
        else:
            log.warning("expression %r has no channel or recipe on this face; ignored", expression)
    return matrix


def articulation_curve(composed: ComposedTrack, folder: Path, fps: float, frames: int, audio: Audio | None = None) -> np.ndarray:
    """Per-frame articulation: the global modifier, scaled by loudness when enabled.

    ``audio``: the track's audio file as already read (used only when it is that file).
    """
    curve = np.full(frames, composed.info.modifier, dtype=np.float32)
    if composed.info.level_articulation and composed.info.audio:
        from ..speech.audio import loudness_envelope

        path = folder / composed.info.audio
        if audio is not None and audio.path is not None and Path(audio.path).resolve() == path.resolve():
            level = loudness_envelope(audio, fps)
        else:
            level = file_loudness(path, fps)
        level = level[:frames]
        level = np.pad(level, (0, frames - level.shape[0]), constant_values=0.0)
        curve *= ARTICULATION_FLOOR + (1.0 - ARTICULATION_FLOOR) * level.astype(np.float32)
    return curve


def file_loudness(path: Path, fps: float) -> np.ndarray:
    """The loudness envelope of an audio file (read-only), read again only when the file changed.

    An edit re-bakes without touching the audio, so a process making many
    edits of one shot (the studio) reads and resamples it once. The file is
    known by its device, inode, modification and change times and size,
    whatever path names it (a copy that keeps the modification time still
    changes the change time).

    >>> import tempfile, soundfile
    >>> wav = Path(tempfile.mkdtemp()) / "line.wav"
    >>> soundfile.write(wav, np.full(16000, 0.5, dtype=np.float32), 16000)
    >>> first = file_loudness(wav, 24)
    >>> file_loudness(wav, 24) is first, float(first.max())
    (True, 1.0)
    >>> soundfile.write(wav, np.zeros(8000, dtype=np.float32), 16000)
    >>> float(file_loudness(wav, 24).max())
    0.0
    """
    try:
        status = path.stat()
    except OSError:
        return _read_loudness(path, fps)  # load_audio reports the missing file
    key = (status.st_dev, status.st_ino, status.st_mtime_ns, status.st_ctime_ns, status.st_size, float(fps))
    level = _LOUDNESS.get(key)
    if level is None:
        level = _read_loudness(path, fps)
        with _LOUDNESS_LOCK:
            _LOUDNESS[key] = level
            while len(_LOUDNESS) > LOUDNESS_CACHE_FILES:
                del _LOUDNESS[next(iter(_LOUDNESS))]
    return level


_LOUDNESS: dict[tuple[int, int, int, int, int, float], np.ndarray] = {}
_LOUDNESS_LOCK = threading.Lock()


def _read_loudness(path: Path, fps: float) -> np.ndarray:
    from ..speech.audio import load_audio, loudness_envelope

    level = loudness_envelope(load_audio(path), fps)
    level.setflags(write=False)
    return level


def compute_weights(composed: ComposedTrack, channels: Sequence[str], fps: float, frames: int, articulation: np.ndarray) -> np.ndarray:
    """(frames x channels) blend-shape weights of the composed track."""
    markers = check_markers(composed)
    visemes = viseme_set(composed.info.viseme_set).visemes
    speech = viseme_weights(
        markers, visemes, fps, frames, method=composed.info.interpolation,
        articulation=articulation, viseme_set=composed.info.viseme_set,
    )
    drive = drive_matrix(composed.info.viseme_set, channels, recipes=viseme_recipes(), normalise=arkit_name)
    weights = speech.astype(np.float32) @ drive.astype(np.float32)
    if composed.expressions:
        names = sorted({key.expression for key in composed.expressions})
        additive = expression_weights(composed.expressions, names, fps, frames)
        weights += additive.astype(np.float32) @ expression_drive(names, channels)
    return np.clip(weights, 0.0, 1.0)


def write_anim_layer(path: str | os.PathLike[str], channels: Sequence[str], weights: np.ndarray, fps: float) -> Path:
    """Write ``anim.usdc``: the SkelAnimation with one weight sample per frame.

    The layer last written to each of the latest :data:`ANIM_CACHE_FILES`
    paths is kept in memory; writing the same path again with the same
    channels, rate and frame count sets only the frames whose weights
    changed (an edit changes a few), then writes the whole file as before.
    """
    target = str(Path(path).resolve())
    weights = np.ascontiguousarray(weights, dtype=np.float32)
    attribute = ANIM_PRIM.AppendProperty("blendShapeWeights")
    with _ANIM_LOCK:
        kept = _ANIM_LAYERS.pop(target, None)
        if kept is not None and kept.channels == tuple(channels) and kept.fps == fps and kept.weights.shape == weights.shape:
            # Bitwise, so a -0.0 becoming 0.0 is written as a fresh layer would write it.
            changed = np.flatnonzero((kept.weights.view(np.uint32) != weights.view(np.uint32)).any(axis=1))
            write_float_array_samples(kept.layer, attribute, changed, weights[changed], clear_existing=False)
            layer = kept.layer
        else:
            layer = _new_anim_layer(channels, fps)
            write_float_array_samples(layer, attribute, np.arange(weights.shape[0]), weights)
        written = save_layer(layer, path)
        _ANIM_LAYERS[target] = _AnimLayer(layer, tuple(channels), fps, weights.copy())
        while len(_ANIM_LAYERS) > ANIM_CACHE_FILES:
            del _ANIM_LAYERS[next(iter(_ANIM_LAYERS))]
    return written


@dataclass(frozen=True, eq=False)
class _AnimLayer:
    """An anonymous layer as last written to a path, and what it holds."""

    layer: Sdf.Layer
    channels: tuple[str, ...]
    fps: float
    weights: np.ndarray


_ANIM_LAYERS: dict[str, _AnimLayer] = {}
_ANIM_LOCK = threading.Lock()


def _new_anim_layer(channels: Sequence[str], fps: float) -> Sdf.Layer:
    """An anonymous usdc layer with the SkelAnimation and its blend-shape names, no weights yet."""
    layer = Sdf.Layer.CreateAnonymous(".usdc")
    layer.timeCodesPerSecond = fps
    layer.framesPerSecond = fps
    with Sdf.ChangeBlock():
        Sdf.CreatePrimInLayer(layer, FACE_PRIM)
        anim = Sdf.CreatePrimInLayer(layer, ANIM_PRIM)
        anim.specifier = Sdf.SpecifierDef
        anim.typeName = "SkelAnimation"
        shapes = Sdf.AttributeSpec(anim, "blendShapes", Sdf.ValueTypeNames.TokenArray, Sdf.VariabilityUniform)
        shapes.default = list(channels)
    return layer


def bake_stage(stage: Usd.Stage, paths: ShotPaths, composed: ComposedTrack | None = None, audio: Audio | None = None) -> BakeResult:
    """The weights of a composed shot stage (unsaved edits included), checked, not yet written.

    ``composed`` is the stage's track and ``audio`` its audio file, when the caller has already read them.
    """
    composed = composed or read_track(stage, generated_layer=str(paths.track.resolve()))
    fps = stage.GetTimeCodesPerSecond()
    frames = frame_count(composed.info.duration, fps)
    channels = face_channels(stage)
    if not channels:
        raise VisemeSetError(f"the face of shot {paths.folder.name!r} has no blend shapes to drive")
    weights = compute_weights(composed, channels, fps, frames, articulation_curve(composed, paths.folder, fps, frames, audio))
    if not np.isfinite(weights).all():
        raise EditError(f"the composed track of shot {paths.folder.name!r} bakes to weights that are not finite")
    return BakeResult(paths.anim, tuple(channels), frames, fps, weights, composed)


def write_bake(result: BakeResult) -> Path:
    """Write a computed bake to its ``anim.usdc``."""
    return write_anim_layer(result.anim, result.channels, result.weights, result.fps)


def bake(shot: str | os.PathLike[str], written: Sequence[VisemeMarker] = (), audio: Audio | None = None) -> BakeResult:
    """Re-bake ``anim.usdc`` of a shot from its composed track.

    ``written``: the markers just written to the shot's ``track.usda``; those
    no other layer has an opinion on are not read back from the stage.
    ``audio``: the track's audio file as the caller already read it.
    """
    result = _bake_from_disk(ShotPaths.of(shot), written, audio)
    write_bake(result)  # after the stage it read is closed, so saving reloads none of its layers
    return result


def _bake_from_disk(paths: ShotPaths, written: Sequence[VisemeMarker], audio: Audio | None) -> BakeResult:
    stage = open_shot(paths.shot)
    remove_stale_temporaries(paths.folder)  # like every writer of a shot folder
    known = {marker.name: as_stored(marker) for marker in written}
    composed = read_track(stage, generated_layer=str(paths.track.resolve()), written=known)
    for orphan in composed.orphans:
        log.warning("orphaned edit %s in %s: its marker is no longer generated (kept)", orphan.path, ", ".join(orphan.layers))
    return bake_stage(stage, paths, composed, audio)
