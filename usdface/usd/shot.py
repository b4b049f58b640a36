"""The shot folder and its USD layer stack.

A shot is a folder::

    shot.usda    root layer: stage metadata, /Shot, the face reference, the audio prim
    edits.usda   a person's overrides (strongest sublayer; never rewritten by usdface)
    anim.usdc    SkelAnimation with baked blend-shape weights (derived, re-baked freely)
    track.usda   the generated viseme markers and expression keys (regenerated freely)
    face.usdc    the built-in face asset, when the shot uses it
    dialogue.wav synthesised speech, for ``usdface speak``
    edits-<hash>.wav  a spoken line's audio with words a person's edits spoke again (named by its content)

``shot.usda`` sublayers ``[edits.usda, anim.usdc, track.usda]`` (strongest
first) and is rewritten only when its content would change (new audio
length, fps or face). Folders that hold other files but no usdface shot are
refused, so usdface never writes into a folder that is not its own.
"""

from __future__ import annotations

import functools
import math
import os
import threading
from dataclasses import dataclass, replace
from pathlib import Path

from pxr import Sdf, Tf, Usd

from .. import __version__
from ..errors import FaceModelError, OutputError, StageError
from ..fileio import atomic_write_text, check_output_path, remove_stale_temporaries
from . import names
from .layers import check_sublayers, open_stage, save_layer

SHOT_PRIM = Sdf.Path("/Shot")
FACE_PRIM = SHOT_PRIM.AppendChild("Face")
ANIM_PRIM = FACE_PRIM.AppendChild("Anim")
AUDIO_PRIM = SHOT_PRIM.AppendChild("Audio")
TRACK_PRIM = SHOT_PRIM.AppendChild("VisemeTrack")
SUPPORTED_FPS = (24, 25, 30, 48, 60)
MAX_FPS = 1000
LAYER_DATA_KEY = "usdface"


@dataclass(frozen=True)
class ShotPaths:
    """The files of one shot folder."""

    folder: Path

    @property
    def shot(self) -> Path:
        return self.folder / "shot.usda"

    @property
    def edits(self) -> Path:
        return self.folder / "edits.usda"

    @property
    def anim(self) -> Path:
        return self.folder / "anim.usdc"

    @property
    def track(self) -> Path:
        return self.folder / "track.usda"

    @property
    def builtin_face(self) -> Path:
        return self.folder / "face.usdc"

    @property
    def dialogue(self) -> Path:
        return self.folder / "dialogue.wav"

    def own_files(self) -> tuple[Path, ...]:
        """The files usdface writes in a shot folder."""
        return (self.shot, self.edits, self.anim, self.track, self.builtin_face, self.dialogue)

    @classmethod
    def of(cls, shot_or_folder: str | os.PathLike[str]) -> ShotPaths:
        """The paths of the shot whose ``shot.usda`` (or folder) is given."""
        path = Path(shot_or_folder)
        return cls(path.parent if path.suffix in (".usda", ".usd", ".usdc") else path)


def frame_count(duration: float, fps: float) -> int:
    """Frames 0..N that cover ``duration`` seconds at ``fps`` (N + 1 of them)."""
    return int(math.ceil(round(duration * fps, 6))) + 1


def is_shot_folder(folder: Path) -> bool:
    """Whether ``folder`` holds a shot written by usdface."""
    shot = ShotPaths(folder).shot
    if not shot.is_file():
        return False
    try:
        layer = Sdf.Layer.OpenAsAnonymous(str(shot), metadataOnly=True)
    except Tf.ErrorException:
        return False
    return layer is not None and LAYER_DATA_KEY in dict(layer.customLayerData)


def prepare_folder(folder: str | os.PathLike[str]) -> ShotPaths:
    """Make ``folder`` ready for a shot: create it, or check it is a usdface shot.

    Raises :class:`OutputError` for a path that is a file, a folder holding
    other files but no usdface shot, or a folder that cannot be written.
    """
    folder = check_output_path(folder, folder=True)
    if folder.exists() and not folder.is_dir():
        raise OutputError(f"{folder} is a file, not a shot folder")
    if folder.is_dir():
        own = {p.name for p in ShotPaths(folder).own_files()}
        entries = [p.name for p in folder.iterdir() if not p.name.startswith(".") and p.name not in own]
        if entries and not is_shot_folder(folder):
            shown = ", ".join(sorted(entries)[:5]) + (", ..." if len(entries) > 5 else "")
            raise OutputError(
                f"{folder} holds files that are not a usdface shot ({shown}); use an empty or new folder"
            )
        if not os.access(folder, os.W_OK):
            raise OutputError(f"{folder} is not writable")
        remove_stale_temporaries(folder)
    else:
        try:
            folder.mkdir(parents=True)
        except OSError as exc:
            raise OutputError(f"cannot create {folder}: {exc.strerror}") from exc
    return ShotPaths(folder)


@dataclass(frozen=True)
class FaceAssetInfo:
    """What a shot needs to know about the face asset it references."""

    path: Path
    root: Sdf.Path
    skeleton: Sdf.Path  # in the asset's namespace
    up_axis: str
    meters_per_unit: float


def inspect_face_asset(path: str | os.PathLike[str]) -> FaceAssetInfo:
    """Find the SkelRoot and Skeleton of a face asset and its stage units.

    The answer is remembered for the file as it is (its size and modification
    time), so the shots of a batch that share one face inspect it once; a
    face :func:`remember_face_asset` was told about is not inspected at all
    while it stays as it was.
    """
    path = Path(path)
    try:
        stat = path.stat()
    except OSError:
        return _inspect_face_asset(path)  # reports the missing file
    resolved = path.resolve()
    known = _known_faces.get((resolved, stat.st_size, stat.st_mtime_ns))
    if known is not None:
        return replace(known, path=path)
    return _inspect_unchanged_face_asset(path, resolved, stat.st_size, stat.st_mtime_ns)


# (resolved path, size, modification time) -> the inspection of a face whose bytes are those of an inspected one
_known_faces: dict[tuple[Path, int, int], FaceAssetInfo] = {}
_KNOWN_FACES_LOCK = threading.Lock()
KNOWN_FACES_KEPT = 16


def remember_face_asset(info: FaceAssetInfo) -> None:
    """Take ``info`` as the inspection of the file at ``info.path`` as it is now.

    For a copy of a face already inspected (the built-in face placed into a
    shot from the cache, where its inspection is kept): once the file changes
    it is inspected again.
    """
    stat = info.path.stat()
    with _KNOWN_FACES_LOCK:
        _known_faces[(info.path.resolve(), stat.st_size, stat.st_mtime_ns)] = info
        while len(_known_faces) > KNOWN_FACES_KEPT:
            del _known_faces[next(iter(_known_faces))]


@functools.lru_cache(maxsize=16)
def _inspect_unchanged_face_asset(path: Path, resolved: Path, size: int, mtime_ns: int) -> FaceAssetInfo:
    """``path`` as given (the answer names it) and the file it is now (a relative path follows the working folder)."""
    return _inspect_face_asset(path)


def _inspect_face_asset(path: Path) -> FaceAssetInfo:
    stage = open_stage(path, Usd.Stage.LoadNone)
    root = stage.GetDefaultPrim()
    if not root or not root.IsA(names.schema_type(names.SKEL_ROOT)):
        raise StageError(f"{path}: the default prim must be a SkelRoot (found {root.GetPath() if root else 'none'})")
    skeleton, mesh = names.schema_type(names.SKELETON), names.schema_type(names.MESH)
    skeletons = [prim.GetPath() for prim in Usd.PrimRange(root) if prim.IsA(skeleton)]
    if not skeletons:
        raise StageError(f"{path}: no Skeleton under {root.GetPath()}")
    for prim in Usd.PrimRange(root):
        if prim.IsA(mesh):
            _check_mesh_can_be_evaluated(path, prim)
    return FaceAssetInfo(
        Path(path), root.GetPath(), skeletons[0], names.stage_up_axis(stage), names.stage_meters_per_unit(stage)
    )


def _check_mesh_can_be_evaluated(path: Path, prim: Usd.Prim) -> None:
    """Refuse a mesh whose rest points, or the blend shapes it binds, cannot be evaluated (NaN, offsets that do not fit)."""
    import numpy as np

    points = np.asarray(prim.GetAttribute(names.POINTS).Get() or [], dtype=np.float64)
    if not np.isfinite(points).all():
        raise FaceModelError(f"{path}: the points of {prim.GetPath()} are not all finite (NaN or infinity)")
    count = len(points)
    blend_shape = names.schema_type(names.BLEND_SHAPE)
    for target in prim.GetRelationship(names.SKEL_BLEND_SHAPE_TARGETS).GetTargets():
        shape = prim.GetStage().GetPrimAtPath(target)
        if not (shape and shape.IsA(blend_shape)):
            raise FaceModelError(f"{path}: {prim.GetPath()} binds {target}, which is not a BlendShape")
        indices = shape.GetAttribute(names.POINT_INDICES).Get()
        indices = np.asarray(indices if indices is not None else [], dtype=np.int64)
        if indices.size and (indices.min() < 0 or indices.max() >= count):
            raise FaceModelError(f"{path}: the pointIndices of {target} fall outside the {count} points of {prim.GetPath()}")
        expected = indices.size if indices.size else count
        offsets = [shape.GetAttribute(names.OFFSETS).Get(), *names.inbetween_offsets(shape)]
        for values in offsets:
            values = np.asarray(values if values is not None else [], dtype=np.float64)
            if len(values) != expected:
                raise FaceModelError(f"{path}: {target} has {len(values)} offsets for {expected} points")
            if not np.isfinite(values).all():
                raise FaceModelError(f"{path}: the offsets of {target} are not all finite (NaN or infinity)")


def _relative(target: Path, folder: Path) -> str:
    """An asset path to ``target`` relative to ``folder`` (``./`` prefixed)."""
    relative = os.path.relpath(Path(target).resolve(), folder.resolve())
    return relative if relative.startswith("..") else f"./{relative}"


def _uniform(spec: Sdf.PrimSpec, name: str, type_name: Sdf.ValueTypeName, value: object) -> None:
    Sdf.AttributeSpec(spec, name, type_name, Sdf.VariabilityUniform).default = value


def shot_layer_text(paths: ShotPaths, face: FaceAssetInfo, audio: Path, duration: float, fps: int) -> str:
    """The text of ``shot.usda`` for these inputs (authored with Sdf: nothing is composed)."""
    if fps not in SUPPORTED_FPS:
        raise OutputError(f"fps must be one of {', '.join(map(str, SUPPORTED_FPS))}; got {fps}")
    end = frame_count(duration, fps) - 1
    layer = Sdf.Layer.CreateAnonymous(".usda")
    layer.subLayerPaths = [f"./{paths.edits.name}", f"./{paths.anim.name}", f"./{paths.track.name}"]
    layer.defaultPrim = SHOT_PRIM.name
    layer.timeCodesPerSecond = fps
    layer.framesPerSecond = fps
    layer.startTimeCode = 0
    layer.endTimeCode = end
    layer.customLayerData = {LAYER_DATA_KEY: {"kind": "shot", "version": __version__}}
    layer.pseudoRoot.SetInfo(names.UP_AXIS, face.up_axis)
    layer.pseudoRoot.SetInfo(names.METERS_PER_UNIT, face.meters_per_unit)

    shot = Sdf.PrimSpec(layer, SHOT_PRIM.name, Sdf.SpecifierDef, "Xform")
    shot.kind = "assembly"
    face_prim = Sdf.PrimSpec(shot, FACE_PRIM.name, Sdf.SpecifierDef)
    face_prim.referenceList.Prepend(Sdf.Reference(_relative(face.path, paths.folder), face.root))
    skeleton = Sdf.CreatePrimInLayer(layer, FACE_PRIM.AppendPath(face.skeleton.MakeRelativePath(face.root)))
    skeleton.SetInfo("apiSchemas", Sdf.TokenListOp.Create(prependedItems=["SkelBindingAPI"]))
    source = Sdf.RelationshipSpec(skeleton, names.SKEL_ANIMATION_SOURCE, custom=False)
    source.targetPathList.explicitItems = [ANIM_PRIM]

    audio_prim = Sdf.PrimSpec(shot, AUDIO_PRIM.name, Sdf.SpecifierDef, "SpatialAudio")
    _uniform(audio_prim, names.FILE_PATH, Sdf.ValueTypeNames.Asset, Sdf.AssetPath(_relative(audio, paths.folder)))
    _uniform(audio_prim, names.AURAL_MODE, Sdf.ValueTypeNames.Token, names.NON_SPATIAL)
    _uniform(audio_prim, names.START_TIME, Sdf.ValueTypeNames.TimeCode, Sdf.TimeCode(0))
    _uniform(audio_prim, names.END_TIME, Sdf.ValueTypeNames.TimeCode, Sdf.TimeCode(end))
    return layer.ExportToString()


def write_shot_layers(paths: ShotPaths, face: FaceAssetInfo, audio: Path, duration: float, fps: int) -> Path:
    """Write ``shot.usda`` (only if it changes) and an empty ``edits.usda`` if missing."""
    text = shot_layer_text(paths, face, audio, duration, fps)
    if not paths.shot.is_file() or _without_header(paths.shot.read_text()) != _without_header(text):
        atomic_write_text(paths.shot, text)
    if not paths.edits.is_file():
        edits = Sdf.Layer.CreateAnonymous(".usda")
        edits.comment = "A person's overrides of the generated viseme track. usdface never rewrites this layer."
        save_layer(edits, paths.edits)
    if not paths.anim.is_file():
        save_layer(Sdf.Layer.CreateAnonymous(".usdc"), paths.anim)
    return paths.shot


def _without_header(text: str) -> str:
    # ExportToString puts the anonymous layer's identifier in a doc line.
    return "\n".join(line for line in text.splitlines() if "anon:" not in line)


def open_shot(path: str | os.PathLike[str]) -> Usd.Stage:
    """Open a shot stage from disk, checking it is a usdface shot."""
    paths = ShotPaths.of(path)
    if not paths.shot.is_file():
        raise StageError(f"no shot at {paths.shot} (make one with usdface speak or usdface sync)")
    if not is_shot_folder(paths.folder):
        raise StageError(f"{paths.shot} is not a usdface shot (not USD, or no usdface layer data)")
    stage = open_stage(paths.shot)
    check_sublayers(stage)
    fps = stage.GetTimeCodesPerSecond()
    if not (math.isfinite(fps) and 0 < fps <= MAX_FPS):
        raise StageError(f"{paths.shot} has timeCodesPerSecond {fps:g}; it must be within 0..{MAX_FPS} (usdface writes {', '.join(map(str, SUPPORTED_FPS))})")
    if not stage.GetPrimAtPath(TRACK_PRIM):
        raise StageError(f"{paths.shot} has no viseme track at {TRACK_PRIM}")
    return stage


def follow_track_audio(stage: Usd.Stage, paths: ShotPaths) -> bool:
    """Point ``/Shot/Audio`` in ``shot.usda`` at the audio the composed track names; returns whether it changed.

    A word spoken again by an edit plays a new audio file that ``edits.usda``
    names on the track prim. The audio prim is authored in ``shot.usda``,
    the root layer, which no sublayer can override, so every save of the
    edits (undo and redo included) makes it follow the track.
    """
    track = stage.GetPrimAtPath(TRACK_PRIM)
    named = track.GetAttribute("audio").Get() if track else None
    root = stage.GetRootLayer()
    spec = root.GetAttributeAtPath(AUDIO_PRIM.AppendProperty(names.FILE_PATH))
    if not isinstance(named, Sdf.AssetPath) or not named.path or spec is None:
        return False
    wanted = os.path.normpath(paths.folder / named.path)
    played = spec.default.path if isinstance(spec.default, Sdf.AssetPath) else ""
    if played and os.path.normpath(paths.folder / played) == wanted:
        return False
    relative = os.path.relpath(wanted, paths.folder)
    spec.default = Sdf.AssetPath(relative if relative.startswith("..") else f"./{relative}")
    save_layer(root, paths.shot)
    return True
