"""One shot opened in the studio: its composed state, its edits, undo and redo.

Every change goes through :class:`~usdface.usd.edits.ShotEditor` (or
:func:`~usdface.usd.edits.revert_edits` for undo and redo) against the
version of ``edits.usda`` the browser last saw, so a change made underneath
(a CLI edit, another tab) is refused with
:class:`~usdface.errors.EditConflictError` instead of being overwritten.
The history lives as long as the session (or until the page reloads the
shot): each saved edit records the bytes of ``edits.usda`` before and after
it, and a change of the derivation options (which regenerates
``track.usda``) the bytes of both files, so undo and redo put back exactly
what was there. Messages name the shot by its folder's name, never by its
absolute path.
"""

from __future__ import annotations

import base64
import hashlib
import os
import threading
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pxr import Sdf, UsdMedia

from ..errors import EditConflictError, EditError, OptionError
from ..fileio import atomic_write_bytes
from ..interchange import adapters
from ..interpolation import interpolators
from ..phonemes import phoneme_class
from ..speech.confidence import needs_review
from ..usd.bake import BakeResult, face_channels
from ..usd.baked_weights import read_baked_weights
from ..usd.edits import ShotEditor, edit_lock, edits_version, revert_edits
from ..usd.shot import AUDIO_PRIM, ShotPaths, open_shot
from ..usd.track_prims import ComposedTrack, read_track
from ..visemes import viseme_set, viseme_sets
from ..visemes.markers import VisemeMarker
from ..visemes.reduction import LEVEL_SETS
from .actions import SHOT_ACTIONS, apply_action

WAVEFORM_RATE = 200  # peak values per second of audio
# What the options panel offers (reduction levels as ``usdface speak --reduction`` takes them).
CHOICES = {"reduction": sorted(LEVEL_SETS), "interpolation": list(interpolators()), "visemes": list(viseme_sets())}
# The export menu: every interchange format that can be written, with the extension its download gets.
EXPORT_FORMATS = [{"name": a.name, "title": a.title, "suffix": a.suffixes[0]} for a in adapters() if a.can_export]


@dataclass(frozen=True)
class _Step:
    """One saved change: the bytes of edits.usda before and after it (and of track.usda, when it changed too)."""

    label: str
    before: bytes
    after: bytes
    track_before: bytes | None = None
    track_after: bytes | None = None


class ShotSession:
    """The studio's view of one shot; every method is safe to call from several threads."""

    def __init__(self, shot: str | os.PathLike[str]) -> None:
        self.paths = ShotPaths(ShotPaths.of(shot).folder.resolve())
        # Held open so the face asset stays in USD's layer cache for every edit and bake.
        self.stage = open_shot(self.paths.shot)
        self._lock = threading.RLock()
        self._undo: list[_Step] = []
        self._redo: list[_Step] = []
        self._waveform: dict[str, Any] | None = None
        self._waveform_of: Path | None = None  # the audio file _waveform was made from (a retyped TTS word changes it)
        self._glb: bytes | None = None

    # -- reading -----------------------------------------------------------
    def version(self) -> str:
        """The content hash of edits.usda on disk."""
        return edits_version(self.paths.shot)

    def audio_path(self) -> Path | None:
        """The dialogue file the shot's ``/Shot/Audio`` prim points at, if it exists."""
        prim = self.stage.GetPrimAtPath(AUDIO_PRIM)
        asset = UsdMedia.SpatialAudio(prim).GetFilePathAttr().Get() if prim else None
        resolved = Path(asset.resolvedPath) if asset and asset.resolvedPath else None
        return resolved if resolved is not None and resolved.is_file() else None

    def face_glb(self) -> bytes:
        """The face as glTF 2.0 binary (one mesh per part, one morph target per blend shape), made once."""
        with self._lock:
            if self._glb is None:
                from ..interchange.gltf import glb_bytes

                self._glb = glb_bytes(self.stage, animation=False)
            return self._glb

    def _refresh(self) -> None:
        """Pick up layers written by other processes (a CLI edit or bake)."""
        for path in (self.paths.shot, self.paths.edits, self.paths.track, self.paths.anim):
            layer = Sdf.Layer.Find(str(path.resolve()))
            if layer is not None:
                layer.Reload()

    def _baked(self) -> tuple[tuple[str, ...], np.ndarray]:
        baked = read_baked_weights(self.stage)
        return baked.channels, baked.weights

    def state(self) -> dict[str, Any]:
        """Everything the page shows: track, expressions, words, waveform, weights, version."""
        with self._lock:
            self._refresh()
            channels, weights = self._baked()
            described = self._describe(channels, weights)
            described["waveform"] = self.waveform(described["duration"])
            return described

    def _describe(self, channels: tuple[str, ...], weights: np.ndarray, composed: ComposedTrack | None = None) -> dict[str, Any]:
        """The state after a change (``composed``: the track just baked, else read): everything but the waveform."""
        if composed is None:
            composed = read_track(self.stage, generated_layer=str(self.paths.track.resolve()))
        fps = float(self.stage.GetTimeCodesPerSecond())
        visemes = viseme_set(composed.info.viseme_set)
        info = composed.info
        return {
            "version": self.version(),
            "shot": self.paths.folder.name,
            "audio": _audio_name(self.audio_path()),
            "fps": fps,
            "duration": composed.info.duration,
            "frames": int(weights.shape[0]),
            "language": language_of(composed.info.language),
            "visemeSet": visemes.name,
            "visemes": [{"name": v, "klass": k} for v, k in viseme_classes(visemes.phoneme_to_viseme, visemes.visemes).items()],
            "markers": _markers(composed),
            "words": _words(composed),
            "expressions": [_expression(k) for k in composed.expressions],
            "expressionNames": _expression_names(composed, face_channels(self.stage)),
            "orphans": [o.path for o in composed.orphans],
            "channels": list(channels),
            "weights": base64.b64encode(np.ascontiguousarray(weights, dtype="<f4").tobytes()).decode("ascii"),
            "history": {"undo": len(self._undo), "redo": len(self._redo)},
            "animationLayers": self._animation_layers(),
            "options": {"reduction": info.reduction, "interpolation": info.interpolation, "modifier": info.modifier,
                        "visemes": info.viseme_set},
            "choices": CHOICES,
            "exportFormats": EXPORT_FORMATS,
        }

    def waveform(self, duration: float) -> dict[str, Any]:
        """Peak levels of the dialogue, ``WAVEFORM_RATE`` per second, as 0..255 (made again only when the audio file changes)."""
        path = self.audio_path()
        if self._waveform is None or path != self._waveform_of:
            from ..speech.audio import load_audio

            self._waveform_of = path
            peaks: list[int] = []
            if path is not None:
                audio = load_audio(path)
                size = max(1, audio.sample_rate // WAVEFORM_RATE)
                usable = audio.samples[: audio.samples.size // size * size].reshape(-1, size)
                level = np.abs(usable).max(axis=1) if usable.size else np.zeros(0)
                top = float(level.max()) if level.size else 0.0
                peaks = np.round(255 * level / top).astype(int).tolist() if top > 0 else [0] * level.size
            self._waveform = {"rate": WAVEFORM_RATE, "peaks": peaks, "duration": duration}
        return self._waveform

    # -- changing ----------------------------------------------------------
    def edit(self, action: Any, version: str) -> dict[str, Any]:
        """Apply one action (see :mod:`usdface.studio.actions`) made against ``version``; save; re-bake."""
        if isinstance(action, Mapping) and action.get("type") in SHOT_ACTIONS:
            return self._shot_action(action, version)
        with self._lock:
            self._refresh()
            before = self.paths.edits.read_bytes()
            try:
                editor = ShotEditor(self.paths.shot, expected_version=version)
                label = apply_action(editor, action)
                result = editor.save()
            except Exception:
                self._discard_unsaved()
                raise
            self._undo.append(_Step(label, before, self.paths.edits.read_bytes()))
            self._redo.clear()
            return self._after(result)

    def _shot_action(self, action: Mapping[str, Any], version: str) -> dict[str, Any]:
        """An action on track.usda and edits.usda together (the derivation options): both files' bytes go in the history."""
        with self._lock:
            self._refresh()
            if version != self.version():
                raise EditConflictError("edits.usda changed outside this page (a command, another tab); reload the shot first")
            before, track_before = self.paths.edits.read_bytes(), self.paths.track.read_bytes()
            try:
                label, notes = SHOT_ACTIONS[action["type"]](self.paths.shot, action, version)
            except Exception:
                self._put_back(before, track_before)
                raise
            self._refresh()
            self._undo.append(_Step(label, before, self.paths.edits.read_bytes(), track_before, self.paths.track.read_bytes()))
            self._redo.clear()
            reply = self._describe(*self._baked())
            if notes:
                reply["notice"] = self.public("; ".join(notes))
            return reply

    def _put_back(self, edits: bytes, track: bytes) -> None:
        """After a refused shot action: the two files as they were, if it wrote either."""
        with edit_lock(self.paths):
            for path, content in ((self.paths.track, track), (self.paths.edits, edits)):
                if path.read_bytes() != content:
                    atomic_write_bytes(path, content)
        self._discard_unsaved()
        self._refresh()

    def reload(self) -> dict[str, Any]:
        """The shot as it is on disk now, with the undo and redo history dropped (it was made against older files)."""
        with self._lock:
            self._undo.clear()
            self._redo.clear()
            self._discard_unsaved()
            self._refresh()
            return self._describe(*self._baked())

    def export(self, name: str) -> tuple[bytes, str]:
        """The shot in the interchange format called ``name`` and a file name for it; nothing is written."""
        from ..interchange import adapter

        chosen = adapter(name)
        if not chosen.can_export:
            raise EditError(f"{chosen.title} can be imported but not exported")
        with self._lock:
            self._refresh()
            return chosen.export_bytes(self.paths.folder), f"{self.paths.folder.name}{chosen.suffixes[0]}"

    def public(self, message: str) -> str:
        """``message`` for the page: the shot folder's absolute path replaced by the shot's name."""
        message = message.replace(str(self.paths.folder), self.paths.folder.name)
        return message.replace(str(self.paths.folder.parent) + os.sep, "")

    def undo(self, version: str) -> dict[str, Any]:
        """Put edits.usda back as it was before the last studio edit."""
        return self._travel(self._undo, self._redo, version, backwards=True)

    def redo(self, version: str) -> dict[str, Any]:
        """Apply again the last edit undone."""
        return self._travel(self._redo, self._undo, version, backwards=False)

    def _travel(self, source: list[_Step], target: list[_Step], version: str, backwards: bool) -> dict[str, Any]:
        word = "undo" if backwards else "redo"
        with self._lock:
            self._refresh()
            if not source:
                raise EditError(f"nothing to {word}")
            step = source[-1]
            expected = _sha(step.after if backwards else step.before)
            if version != expected:
                current = self.version()
                if current != expected:
                    source.clear()
                    target.clear()
                    raise EditConflictError(
                        f"edits.usda changed outside the studio; the {word} history before that change was dropped"
                    )
                raise EditConflictError("this page is behind edits.usda; reload it first")
            track = step.track_before if backwards else step.track_after
            if track is not None:
                return self._travel_files(source, target, step, track, version, backwards)
            try:
                result = revert_edits(self.paths.shot, step.before if backwards else step.after, expected_version=version)
            except Exception:
                self._discard_unsaved()
                raise
            target.append(source.pop())
            return self._after(result)

    def _travel_files(self, source: list[_Step], target: list[_Step], step: _Step, track: bytes, version: str,
                      backwards: bool) -> dict[str, Any]:
        """Undo or redo a step that changed track.usda too: its bytes first, then edits.usda's (checked and re-baked)."""
        expected_track = step.track_after if backwards else step.track_before
        current = self.paths.track.read_bytes()
        if current != expected_track:
            source.clear()
            target.clear()
            raise EditConflictError("track.usda was made again outside the studio; the undo and redo history was dropped")
        with edit_lock(self.paths):
            atomic_write_bytes(self.paths.track, track)
        self._refresh()
        try:
            result = revert_edits(self.paths.shot, step.before if backwards else step.after, expected_version=version)
        except Exception:
            with edit_lock(self.paths):
                atomic_write_bytes(self.paths.track, current)
            self._discard_unsaved()
            self._refresh()
            raise
        target.append(source.pop())
        return self._after(result)

    def _after(self, result: BakeResult | None) -> dict[str, Any]:
        self._refresh()
        if result is None or self._animation_layers():  # a capture layer above the bake wins, as in any other USD reader
            return self._describe(*self._baked())
        return self._describe(tuple(result.channels), np.asarray(result.weights, dtype=np.float32), result.composed)

    def _animation_layers(self) -> list[str]:
        """Layers edits.usda puts above anim.usdc (a Live Link Face capture): they override the baked weights."""
        layer = Sdf.Layer.FindOrOpen(str(self.paths.edits.resolve()))
        return list(layer.subLayerPaths) if layer is not None else []

    def _discard_unsaved(self) -> None:
        """Drop in-memory changes to edits.usda left by a refused edit (USD shares open layers)."""
        layer = Sdf.Layer.Find(str(self.paths.edits.resolve()))
        if layer is not None:
            layer.Reload(force=True)


def _audio_name(path: Path | None) -> str:
    """What the page knows the dialogue by: its file's name (a word spoken again makes another file), '' for none."""
    return path.name if path is not None else ""


def _sha(content: bytes) -> str:
    return hashlib.sha256(content).hexdigest()


def viseme_classes(phoneme_to_viseme: Mapping[str, str], visemes: tuple[str, ...]) -> dict[str, str]:
    """Each viseme's articulation class: the most common class of the phonemes it shows.

    >>> from usdface.visemes import viseme_set
    >>> fd10 = viseme_set("fd10")
    >>> classes = viseme_classes(fd10.phoneme_to_viseme, fd10.visemes)
    >>> classes["MBP"], classes["sil"]
    ('plosive', 'silence')
    """
    counts: dict[str, Counter[str]] = {v: Counter() for v in visemes}
    for phoneme, viseme in phoneme_to_viseme.items():
        counts.setdefault(viseme, Counter())[phoneme_class(phoneme).value] += 1
    return {v: (c.most_common(1)[0][0] if c else "silence") for v, c in counts.items()}


def language_of(code: str) -> dict[str, Any]:
    """What the page needs of the shot's language: its code (the ``lang`` of the words and phones), name and direction.

    ``phonesLang`` is the ``lang`` of the phone labels: IPA (BCP 47's ``fonipa``
    variant) in every language but English, whose phonemes are ARPAbet. A code
    the language table lacks (a hand-edited shot) is shown left to right.
    """
    from ..languages import language

    try:
        known = language(code)
    except OptionError:
        return {"code": code, "name": code, "rtl": False, "script": "", "phonesLang": code}
    phones = known.code
    if not known.english:
        base, private, rest = known.code.partition("-x-")
        phones = f"{base}-fonipa" + (f"-x-{rest}" if private else "")
    return {"code": known.code, "name": known.name, "rtl": known.rtl, "script": known.script, "phonesLang": phones}


def _markers(composed: ComposedTrack) -> list[dict[str, Any]]:
    return [
        {
            "name": c.marker.name, "viseme": c.marker.viseme, "start": c.marker.start, "duration": c.marker.duration,
            "phonemes": list(c.marker.phonemes), "word": c.marker.word, "wordIndex": c.marker.word_index,
            "intensity": c.marker.intensity, "reduction": c.marker.reduction, "reason": c.marker.reason,
            "active": c.active, "edited": bool(c.edited_in),
            "confidence": c.marker.confidence, "flagged": c.active and c.marker.word_index >= 0 and needs_review(c.marker.confidence),
        }
        for c in composed.markers
    ]


def _words(composed: ComposedTrack) -> list[dict[str, Any]]:
    """One span per spoken word with the phonemes its active markers show.

    The span runs from the first to the last of its shown markers (active, not
    dropped), as ``ShotEditor.word_span`` has it and a word drag moves them;
    a word whose markers are all dropped spans those.
    """
    by_word: dict[int, list[VisemeMarker]] = {}
    for marker in composed.active_markers():
        if marker.word_index >= 0 and marker.word:
            by_word.setdefault(marker.word_index, []).append(marker)
    words = []
    for index, markers in by_word.items():
        spanned = [m for m in markers if m.reduction != "dropped"] or markers
        words.append({"index": index, "word": markers[0].word, "phonemes": [p for m in markers for p in m.phonemes],
                      "start": min(m.start for m in spanned), "end": max(m.start + m.duration for m in spanned)})
    return sorted(words, key=lambda w: w["start"])


def _expression(key: Any) -> dict[str, Any]:
    return {"name": key.name, "expression": key.expression, "start": key.start, "duration": key.duration,
            "weight": key.weight, "ramp": key.ramp, "origin": key.origin}


def _expression_names(composed: ComposedTrack, channels: tuple[str, ...]) -> list[str]:
    """Expressions a person can add: those on the track plus the usual ones the face can show."""
    from ..visemes.recipes import recipes_for_channels

    usual = ("blink", "browRaise", "smileClosed")
    known = set(channels) | set(recipes_for_channels(channels))
    names = {k.expression for k in composed.expressions} | {n for n in usual if n in known}
    return sorted(names)
