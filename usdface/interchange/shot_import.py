"""An imported track becomes a shot: the file's timing, usdface's face, bake and layers.

Viseme markers are written to ``track.usda`` as they are (their viseme set
becomes the track's; reduction level 1, ``source = "manual"``); phonemes go
through the usual viseme mapping and reduction (:func:`usdface.pipeline.build_shot`).
The dialogue is ``audio`` if given, else the sound file the format names
when it exists, else the ``dialogue.wav`` of the shot already in the
folder, else a silent ``dialogue.wav`` of the track's length (and
loudness-driven articulation is off). The shot's language is
``options.language`` (English when None).
"""

from __future__ import annotations

import logging
import math
import os
import wave
from dataclasses import replace
from pathlib import Path

import soundfile

from ..errors import AudioError, InputLimitError
from ..expressions import generate_blinks, generate_brow_raises
from ..fileio import atomic_path
from ..pipeline import ShotOptions, build_shot, face_asset
from ..speech.audio import MAX_DURATION_S
from ..track import DEFAULT_LANGUAGE, fill_silence
from ..usd.bake import bake
from ..usd.shot import SUPPORTED_FPS, inspect_face_asset, prepare_folder, write_shot_layers
from ..usd.track_prims import TrackInfo, write_track_layer
from .model import ImportedTrack

SILENT_RATE = 16000
log = logging.getLogger(__name__)


def _audio_length(audio: Path) -> float:
    try:
        return float(soundfile.info(str(audio)).duration)
    except (RuntimeError, soundfile.LibsndfileError) as exc:
        raise AudioError(f"cannot read {audio}: {exc}") from None


def _silence(path: Path, duration: float) -> Path:
    with atomic_path(path) as tmp:
        with wave.open(str(tmp), "wb") as out:
            out.setnchannels(1)
            out.setsampwidth(2)
            out.setframerate(SILENT_RATE)
            out.writeframes(b"\0\0" * max(1, int(round(duration * SILENT_RATE))))
    return path


def shot_from_import(
    imported: ImportedTrack,
    out_dir: str | os.PathLike[str],
    audio: str | os.PathLike[str] | None = None,
    options: ShotOptions | None = None,
) -> Path:
    """Author the shot of ``imported`` in ``out_dir``; returns ``shot.usda``."""
    options = options or ShotOptions()
    language = options.language or DEFAULT_LANGUAGE
    if options.fps == ShotOptions().fps and imported.fps in SUPPORTED_FPS:
        options = replace(options, fps=int(imported.fps))
    paths = prepare_folder(out_dir)
    sound = Path(audio) if audio is not None else imported.audio
    if sound is None and paths.dialogue.is_file() and (paths.folder / "shot.usda").is_file():
        sound = paths.dialogue  # re-importing into a shot keeps its dialogue rather than silencing it
        log.info("keeping the dialogue %s of the shot", sound)
    if sound is not None and not sound.is_file():
        raise AudioError(f"audio file {sound} does not exist")
    duration = max(imported.duration, _audio_length(sound) if sound else 0.0)
    if not math.isfinite(duration) or duration > MAX_DURATION_S:
        raise InputLimitError(f"the imported track lasts {duration:g} s; lines are limited to {MAX_DURATION_S:g} s (3 hours)")
    if sound is None:
        sound = _silence(paths.dialogue, duration)
        options = replace(options, level_articulation=False)
    if imported.phonemes is not None:
        track = imported.phonemes
        track = replace(track, segments=fill_silence([s for s in track.segments if not s.is_silence], duration), duration=duration, audio=sound,
                        language=language)
        return build_shot(track, paths, options, sound)

    face = inspect_face_asset(face_asset(paths, options.face))
    expressions = []
    if options.expressions:
        expressions = [*generate_blinks(duration, options.seed), *generate_brow_raises(duration, options.seed)]
    info = TrackInfo(
        viseme_set=str(imported.viseme_set),
        reduction=1,
        source="manual",
        engine=imported.format,
        transcript=imported.transcript,
        language=language,
        audio=os.path.relpath(sound.resolve(), paths.folder.resolve()),
        duration=duration,
        interpolation=options.interpolation,
        modifier=options.modifier,
        level_articulation=options.level_articulation,
    )
    write_track_layer(paths.track, info, imported.markers, expressions)
    write_shot_layers(paths, face, sound, duration, options.fps)
    bake(paths.shot)
    return paths.shot
