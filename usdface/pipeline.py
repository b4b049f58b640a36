"""The end-to-end jobs: ``speak`` (text) and ``sync`` (recorded dialogue) to a USD shot.

Both produce a shot folder (see :mod:`usdface.usd.shot`): they write the
generated layers (``track.usda``, ``anim.usdc``, ``shot.usda`` when it
changes, the built-in ``face.usda``) and never the person's ``edits.usda``,
so running them again on the same folder keeps every edit whose marker
still exists (and reports the others as orphans).
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path

from .errors import InputFileError
from .expressions import generate_blinks, generate_brow_raises
from .track import PhonemeTrack
from .usd.bake import bake
from .usd.shot import ShotPaths, inspect_face_asset, prepare_folder, write_shot_layers
from .usd.track_prims import TrackInfo, write_track_layer
from .visemes import markers_from_phonemes, resolve_reduction

log = logging.getLogger(__name__)

BUILTIN = "builtin"


@dataclass(frozen=True)
class ShotOptions:
    """How a line becomes a shot (the options shared by ``speak`` and ``sync``)."""

    face: str | os.PathLike[str] = BUILTIN
    fps: int = 24
    visemes: str | None = None
    reduction: int = 3
    interpolation: str = "linear"
    modifier: float = 1.0
    seed: int = 0
    expressions: bool = True
    level_articulation: bool = True


def _face_asset(paths: ShotPaths, face: str | os.PathLike[str]) -> Path:
    """The face asset the shot references: the built-in one is (re)written into the shot."""
    name = str(face)
    if name == BUILTIN or name.startswith(f"{BUILTIN}:"):
        from .face import builtin_face, write_face_asset

        variant = int(name.split(":", 1)[1]) if ":" in name else 0
        return write_face_asset(builtin_face(variant), paths.builtin_face)
    path = Path(face)
    if not path.is_file():
        raise InputFileError(f"face asset {path} does not exist (use 'builtin' or a .usd/.usda/.usdc file)")
    return path


def build_shot(track: PhonemeTrack, paths: ShotPaths, options: ShotOptions, audio: Path) -> Path:
    """Author the shot in ``paths`` (see :func:`prepare_folder`) from a phoneme track and its audio."""
    face = inspect_face_asset(_face_asset(paths, options.face))
    viseme_set = resolve_reduction(options.visemes or "fd16", options.reduction).viseme_set
    markers = markers_from_phonemes(track, viseme_set=viseme_set, reduction=options.reduction)
    expressions = []
    if options.expressions:
        expressions = [*generate_blinks(track.duration, options.seed), *generate_brow_raises(track.duration, options.seed)]
    audio_relative = os.path.relpath(audio.resolve(), paths.folder.resolve())
    info = TrackInfo(
        viseme_set=viseme_set,
        reduction=options.reduction,
        source=track.source,
        engine=track.engine,
        transcript=track.transcript,
        audio=audio_relative,
        duration=track.duration,
        interpolation=options.interpolation,
        modifier=options.modifier,
        level_articulation=options.level_articulation,
    )
    write_track_layer(paths.track, info, markers, expressions)
    write_shot_layers(paths, face, audio, track.duration, options.fps)
    for warning in track.warnings:
        log.warning("%s", warning)
    bake(paths.shot)
    return paths.shot


def speak(
    text: str,
    out_dir: str | os.PathLike[str],
    engine: str = "espeak-ng",
    voice: str | None = None,
    options: ShotOptions | None = None,
) -> Path:
    """Synthesise ``text`` and author its shot in ``out_dir``; returns ``shot.usda``."""
    from .speech import synthesize

    options = options or ShotOptions()
    paths = prepare_folder(out_dir)
    track = synthesize(text, out_wav=paths.dialogue, engine=engine, voice=voice)
    return build_shot(track, paths, options, paths.dialogue)


def sync(
    audio: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    transcript: str | None = None,
    options: ShotOptions | None = None,
) -> Path:
    """Time recorded dialogue (aligned to ``transcript`` if given) and author its shot."""
    from .speech import phonemes_for_audio

    options = options or ShotOptions()
    audio = Path(audio)
    paths = prepare_folder(out_dir)
    track = phonemes_for_audio(audio, transcript=transcript)
    return build_shot(track, paths, options, audio)
