"""Non-destructive edits of a shot's viseme track, written only into ``edits.usda``.

Every edit goes through the stage's edit target set to the edits layer, so
the generated ``track.usda`` is never touched and regenerating the line keeps
the edits. An edit is checked against the composed track before it is saved
(the edits layer is left as it was when the result would be invalid), and
the shot is re-baked after each saved edit::

    editor = ShotEditor("shot/shot.usda")
    editor.retime("w001_p00", start=0.52)
    editor.delete("w002_p01")
    editor.save()

Saving is safe against other writers (another command, the studio, another
tab): it holds a lock file beside ``edits.usda`` and writes only if the
layer's bytes on disk are still those the editor read (its
:func:`edits_version`, a content hash); otherwise it raises
:class:`EditConflictError` and nothing is written. The whole edit, re-bake
included, is checked before ``edits.usda`` is replaced.
"""

from __future__ import annotations

import contextlib
import hashlib
import math
import os
import re
from collections.abc import Iterator
from dataclasses import replace

import filelock
from pxr import Sdf, Tf, Usd

from .. import schema
from ..errors import EditConflictError, EditError, StageError
from ..expressions import ExpressionKey
from ..fileio import atomic_write_bytes, remove_stale_temporaries
from ..visemes.markers import VisemeMarker
from ..visemes.recipes import expression_recipes
from .bake import BakeResult, bake_stage, check_markers, expression_drive, face_channels, write_bake
from .layers import save_layer, usd_error_summary
from .shot import SHOT_PRIM, TRACK_PRIM, ShotPaths, open_shot
from .track_prims import ComposedTrack, read_track, write_expression_key, write_marker

_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
# How long a save waits for another writer of the same shot before giving up.
LOCK_TIMEOUT_S = 30.0
# The rise and fall of a hand-added expression key, in seconds.
DEFAULT_RAMP_S = 0.15
# The shortest duration an edit sets, in seconds: the aligner's frame, the
# shortest phoneme it finds (a marker the speech made may be shorter).
MIN_DURATION_S = 0.01


def edits_version(shot: str | os.PathLike[str] | ShotPaths) -> str:
    """The version of a shot's ``edits.usda``: the SHA-256 of its bytes, in hex."""
    paths = shot if isinstance(shot, ShotPaths) else ShotPaths.of(shot)
    try:
        return hashlib.sha256(paths.edits.read_bytes()).hexdigest()
    except OSError as exc:
        raise StageError(f"cannot read {paths.edits}: {exc.strerror}") from exc


@contextlib.contextmanager
def edit_lock(paths: ShotPaths, timeout: float = LOCK_TIMEOUT_S) -> Iterator[None]:
    """Hold the shot's edit lock (``.edits.usda.lock``, released by the OS if the holder dies)."""
    lock = filelock.FileLock(paths.folder / ".edits.usda.lock", timeout=timeout)
    try:
        lock.acquire()
    except filelock.Timeout as exc:
        raise EditConflictError(f"another edit of {paths.shot} has been saving for over {timeout:g} s; nothing was written, try again") from exc
    try:
        yield
    finally:
        lock.release()


class ShotEditor:
    """Edits of one shot, collected in memory and saved together with :meth:`save`."""

    def __init__(self, shot: str | os.PathLike[str], expected_version: str | None = None) -> None:
        """Open ``shot`` for editing; with ``expected_version``, refuse unless ``edits.usda`` is still that version."""
        self.paths = ShotPaths.of(shot)
        if not self.paths.shot.is_file():
            raise StageError(f"no shot at {self.paths.shot} (make one with usdface speak or usdface sync)")
        self.version = edits_version(self.paths)
        if expected_version is not None and expected_version != self.version:
            raise EditConflictError(f"{self.paths.edits} changed since it was read (another edit, tab or tool); reload and edit again")
        self.stage = open_shot(self.paths.shot)
        edits = self.stage.GetLayerStack(includeSessionLayers=False)
        matching = [layer for layer in edits if layer.realPath and os.path.samefile(layer.realPath, self.paths.edits)]
        if not matching:
            raise EditError(f"{self.paths.shot} does not sublayer {self.paths.edits.name}")
        self.layer: Sdf.Layer = matching[0]
        # The layer may be cached in this process: drop another editor's unsaved
        # changes and pick up what other processes saved.
        self.layer.Reload(force=self.layer.dirty)
        self.stage.SetEditTarget(Usd.EditTarget(self.layer))
        self._content: bytes | None = None
        self._duration: float | None = None  # read once: no edit changes the line's length

    # -- queries -----------------------------------------------------------
    def track(self) -> ComposedTrack:
        """The composed track as it stands with the unsaved edits."""
        return read_track(self.stage, generated_layer=str(self.paths.track.resolve()))

    @property
    def duration(self) -> float:
        """The length of the line in seconds: every marker and key stays within 0..duration."""
        if self._duration is None:
            self._duration = self.track().info.duration
        return self._duration

    def _check_time(self, what: str, value: float, *, positive: bool = False) -> float:
        value = float(value)
        limit = self.duration
        if not math.isfinite(value) or value < 0 or (positive and value == 0) or value > limit:
            bound = "> 0" if positive else ">= 0"
            raise EditError(f"{what} must be a number of seconds {bound} and within the line (0..{limit:.3f} s); got {value:g}")
        return value

    def _check_duration(self, value: float) -> float:
        """A duration a person sets: at least ``MIN_DURATION_S`` and within the line."""
        value = self._check_time("duration", value, positive=True)
        if value < MIN_DURATION_S - 1e-9:
            raise EditError(f"duration must be at least {MIN_DURATION_S:g} s (the aligner's frame); got {value:g} s")
        return value

    def _check_new_name(self, kind: str, name: str) -> None:
        """A name for a new prim on the track: an identifier, free, and none of the shot's own prims' names."""
        if not _IDENTIFIER.match(name):
            raise EditError(f"{kind} name {name!r} is not a valid USD identifier (letters, digits and _, not starting with a digit)")
        if self.stage.GetPrimAtPath(TRACK_PRIM.AppendChild(name)):
            raise EditError(f"a prim named {name!r} is already on the track")
        shot = self.stage.GetPrimAtPath(SHOT_PRIM)
        own = {SHOT_PRIM.name, *(child.GetName() for child in shot.GetAllChildren())} if shot else {SHOT_PRIM.name}
        if name in own:
            raise EditError(f"{kind} name {name!r} is the name of one of the shot's own prims ({', '.join(sorted(own))}); choose another")

    def _marker_prim(self, name: str) -> Usd.Prim:
        prim = self.stage.GetPrimAtPath(TRACK_PRIM.AppendChild(name)) if _IDENTIFIER.match(name) else None
        if not prim or prim.GetTypeName() != schema.VISEME_MARKER:
            known = [c.marker.name for c in self.track().markers]
            close = [n for n in known if n.split("_")[0] == name.split("_")[0]][:8]
            hint = f"; markers of the same word: {', '.join(close)}" if close else ""
            raise EditError(f"no marker named {name!r} on the track{hint}")
        return prim

    # -- edits -------------------------------------------------------------
    def retime(self, name: str, start: float | None = None, duration: float | None = None, trim: bool = False) -> None:
        """Move a marker and/or change how long it is held.

        With ``trim`` the neighbours it would overlap are shortened to make
        room (their overrides go into the edits layer too); without it an
        overlap is reported by :meth:`save`. A deleted or dropped marker is not
        shown, so it takes no room: trimming for it is refused.
        """
        prim = self._marker_prim(name)
        if trim:
            self._check_shown(name)
        if start is not None:
            prim.GetAttribute("start").Set(self._check_time("start", start))
        if duration is not None:
            if duration == 0:
                raise EditError("duration must be > 0 s; got 0 (delete the marker instead)")
            prim.GetAttribute("duration").Set(self._check_duration(duration))
        if trim:
            self._trim_neighbours(name)

    def _check_shown(self, name: str) -> None:
        composed = next(c for c in self.track().markers if c.marker.name == name)
        if not composed.active or composed.marker.reduction == "dropped":
            state = "deleted" if not composed.active else "dropped by the reduction pass"
            raise EditError(f"{name} is {state}, so it takes no room on the track: restore it first to trim its neighbours, "
                            "or retime it without trimming")

    def _trim_neighbours(self, name: str) -> None:
        baked = [m for m in self.track().active_markers() if m.reduction != "dropped" and m.duration > 0]
        moved = next((m for m in baked if m.name == name), None)
        if moved is None:  # a marker held for no time overlaps nothing
            return
        end = moved.start + moved.duration
        for other in baked:
            if other.name == name:
                continue
            other_end = other.start + other.duration
            if other.start < moved.start < other_end:
                self._marker_prim(other.name).GetAttribute("duration").Set(moved.start - other.start)
            elif moved.start <= other.start < end:
                if other_end <= end:
                    raise EditError(f"{name} would cover all of {other.name}; delete {other.name} instead")
                other_prim = self._marker_prim(other.name)
                other_prim.GetAttribute("start").Set(end)
                other_prim.GetAttribute("duration").Set(other_end - end)

    def delete(self, name: str) -> None:
        """Deactivate a marker (it stays in the generated layer; ``restore`` brings it back)."""
        self._marker_prim(name).SetActive(False)

    def restore(self, name: str) -> None:
        """Undo a delete, and un-drop a marker the reduction pass dropped."""
        path = TRACK_PRIM.AppendChild(name)
        spec = self.layer.GetPrimAtPath(path)
        if spec is not None and spec.HasInfo("active"):
            spec.ClearInfo("active")
        prim = self._marker_prim(name)
        if prim.GetAttribute("reduction").Get() == "dropped":
            prim.GetAttribute("reduction").Set("kept")
            prim.GetAttribute("reason").Set("restored by hand")

    def replace_viseme(self, name: str, viseme: str) -> None:
        """Show a different viseme for a marker."""
        self._marker_prim(name).GetAttribute("viseme").Set(viseme)

    def set_intensity(self, name: str, intensity: float) -> None:
        """Scale a marker's articulation (0 = none, 1 = full)."""
        if not 0.0 <= intensity <= 1.0:
            raise EditError(f"intensity must be within 0..1; got {intensity}")
        self._marker_prim(name).GetAttribute("intensity").Set(float(intensity))

    def insert(self, marker: VisemeMarker) -> None:
        """Define a new marker in the edits layer."""
        self._check_new_name("marker", marker.name)
        self._check_time("start", marker.start)
        self._check_duration(marker.duration)
        if not 0.0 <= marker.intensity <= 1.0:
            raise EditError(f"intensity must be within 0..1; got {marker.intensity}")
        write_marker(self.layer, replace(marker, reduction="inserted", reason=marker.reason or "inserted by hand"))

    def insert_viseme(self, viseme: str, start: float, duration: float, intensity: float = 1.0, name: str | None = None) -> str:
        """Insert a marker showing ``viseme``; returns its name (the first free ``ins_<viseme>`` unless given)."""
        marker_name = unique_name(self.stage, f"ins_{viseme}") if name is None else name
        self.insert(VisemeMarker(name=marker_name, viseme=viseme, start=start, duration=duration, phonemes=(), word="",
                                 word_index=-1, intensity=intensity, reduction="inserted", reason="inserted by hand"))
        return marker_name

    def add_expression_key(self, expression: str, start: float, duration: float, weight: float = 1.0,
                           ramp: float = DEFAULT_RAMP_S, name: str | None = None) -> str:
        """Add a key of ``expression``; returns its name (the first free ``key_<expression>`` unless given)."""
        key_name = unique_name(self.stage, f"key_{expression}") if name is None else name
        self.add_expression(ExpressionKey(name=key_name, expression=expression, start=start, duration=duration,
                                          weight=weight, ramp=ramp, origin="manual"))
        return key_name

    def add_expression(self, key: ExpressionKey) -> None:
        """Add a hand-set expression key (a smile, a brow raise, ...)."""
        self._check_new_name("expression key", key.name)
        self._check_time("start", key.start)
        self._check_duration(key.duration)
        if not 0.0 <= key.weight <= 1.0:
            raise EditError(f"an expression key needs a weight within 0..1; got {key.weight}")
        self._check_time("ramp", key.ramp)
        channels = face_channels(self.stage)
        if not expression_drive([key.expression], channels).any():
            known = [name for name in expression_recipes() if expression_drive([name], channels).any()]
            raise EditError(
                f"expression {key.expression!r} drives nothing on this face; use one of {', '.join(known)} "
                "or a blend shape of the face (usdface face info lists them)"
            )
        write_expression_key(self.layer, replace(key, origin="manual"))

    def _expression_prim(self, name: str) -> Usd.Prim:
        prim = self.stage.GetPrimAtPath(TRACK_PRIM.AppendChild(name)) if _IDENTIFIER.match(name) else None
        if not prim or prim.GetTypeName() != schema.EXPRESSION_KEY or not prim.IsActive():
            known = ", ".join(key.name for key in self.track().expressions[:8])
            raise EditError(f"no expression key named {name!r} on the track" + (f" (keys: {known})" if known else ""))
        return prim

    def retime_expression(self, name: str, start: float | None = None, duration: float | None = None) -> None:
        """Move an expression key and/or change how long it is held."""
        prim = self._expression_prim(name)
        if start is not None:
            prim.GetAttribute("start").Set(self._check_time("start", start))
        if duration is not None:
            prim.GetAttribute("duration").Set(self._check_duration(duration))

    def delete_expression(self, name: str) -> None:
        """Remove an expression key: a hand-added one is taken out, a generated one deactivated."""
        prim = self._expression_prim(name)
        spec = self.layer.GetPrimAtPath(prim.GetPath())
        if spec is not None and spec.specifier == Sdf.SpecifierDef:
            del self.layer.GetPrimAtPath(TRACK_PRIM).nameChildren[name]
        else:
            prim.SetActive(False)

    def replace_content(self, content: bytes) -> None:
        """Make the edits layer hold ``content`` (an earlier ``edits.usda``, for undo and redo).

        :meth:`save` then writes these exact bytes, once the result is checked.
        """
        try:
            text = content.decode("utf-8")
            if not self.layer.ImportFromString(text):
                raise StageError("USD did not accept it")
        except (UnicodeDecodeError, Tf.ErrorException, StageError) as exc:
            self.discard()
            reason = usd_error_summary(exc) if isinstance(exc, Tf.ErrorException) else str(exc)
            raise StageError(f"the content given for {self.paths.edits} is not a usda layer: {reason}") from exc
        self._content = content
        self._duration = None

    def discard(self) -> None:
        """Drop the unsaved edits: the layer goes back to what is on disk."""
        self.layer.Reload(force=True)
        self._content = None
        self._duration = None

    # -- saving ------------------------------------------------------------
    def save(self, rebake: bool = True) -> BakeResult | None:
        """Check the whole result, write ``edits.usda`` atomically, re-bake ``anim.usdc``.

        Raises (and writes nothing, leaving the editor's layer as on disk)
        for an invalid result (overlap, unknown viseme, a time outside the
        line, weights that cannot be baked), and :class:`EditConflictError`
        when ``edits.usda`` changed since this editor read it or another
        save holds the lock for too long.
        """
        try:
            with edit_lock(self.paths):
                remove_stale_temporaries(self.paths.folder)
                if edits_version(self.paths) != self.version:
                    raise EditConflictError(
                        f"{self.paths.edits} changed since it was read (another edit, tab or tool); "
                        "nothing was written: reload and edit again"
                    )
                composed = self.track()
                check_markers(composed)
                result = bake_stage(self.stage, self.paths, composed) if rebake else None
                if self._content is not None:
                    atomic_write_bytes(self.paths.edits, self._content)
                    self.layer.Reload(force=True)
                else:
                    save_layer(self.layer, self.paths.edits)
                self._content = None
                self.version = edits_version(self.paths)
                if result is not None:
                    write_bake(result)
                return result
        except BaseException:
            self.discard()
            raise


def revert_edits(shot: str | os.PathLike[str], content: bytes, expected_version: str) -> BakeResult:
    """Put back an earlier ``edits.usda`` (its exact bytes), checked and re-baked like any edit."""
    editor = ShotEditor(shot, expected_version=expected_version)
    editor.replace_content(content)
    result = editor.save()
    assert result is not None
    return result


def unique_name(stage: Usd.Stage, stem: str) -> str:
    """``stem`` or ``stem_2``, ``stem_3`` ... : the first name free under the track."""
    candidate, counter = stem, 1
    while stage.GetPrimAtPath(TRACK_PRIM.AppendChild(candidate)):
        counter += 1
        candidate = f"{stem}_{counter}"
    return candidate
