"""Non-destructive edits of a shot's viseme track, written only into ``edits.usda``.

Every edit goes through the stage's edit target set to the edits layer, so
the generated ``track.usda`` is never touched and regenerating the line keeps
the edits. An edit is checked against the composed track before it is saved
(the edits layer is left as it was when the result would be invalid), and
the shot is re-baked after each saved edit::

    editor = ShotEditor("shot/shot.usda")
    editor.retime("w001_p00", start=0.52)
    editor.delete("w002_p01")
    editor.move_word(3, shift=0.04, trim=True)
    editor.save()

Besides single markers, a whole word moves with its markers
(:meth:`ShotEditor.move_word`), several markers or a span move together
(:meth:`~ShotEditor.move_markers`, :meth:`~ShotEditor.shift_range`), and a
word retyped or re-pronounced gets new markers for its stretch from phones
timed again by the caller (:meth:`~ShotEditor.replace_word`, recorded as a
``UsdFaceWordEdit``). Error messages say what to do in words a person in any
front end understands; they name no command-line option and no file path
beyond a shot's own file names.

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
from collections.abc import Collection, Iterable, Iterator, Sequence
from dataclasses import dataclass, replace

import filelock
from pxr import Sdf, Tf, Usd

from .. import schema
from ..errors import EditConflictError, EditError, StageError
from ..expressions import ExpressionKey
from ..fileio import atomic_write_bytes, remove_stale_temporaries
from ..track import SILENCE, PhonemeSegment, PhonemeTrack, fill_silence
from ..visemes.markers import VisemeMarker, markers_from_phonemes
from ..visemes.recipes import expression_recipes
from .bake import BakeResult, bake_stage, check_markers, expression_drive, face_channels, write_bake
from .layers import save_layer, usd_error_summary
from .shot import SHOT_PRIM, TRACK_PRIM, ShotPaths, follow_track_audio, open_shot
from .track_prims import (
    ComposedTrack,
    WordEdit,
    read_phones,
    read_track,
    read_word_edits,
    word_edit_number,
    write_expression_key,
    write_marker,
    write_word_edit,
)

_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
# How long a save waits for another writer of the same shot before giving up.
LOCK_TIMEOUT_S = 30.0
# The rise and fall of a hand-added expression key, in seconds.
DEFAULT_RAMP_S = 0.15
# The shortest duration an edit sets, in seconds: the aligner's frame, the
# shortest phoneme it finds (a marker the speech made may be shorter).
MIN_DURATION_S = 0.01
# How far (seconds) a time may stray from a stretch's edge and still count as on it (float rounding).
EDGE_TOLERANCE_S = 1e-6


@dataclass(frozen=True)
class WordReplacement:
    """What :meth:`ShotEditor.replace_word` did: markers no longer shown, markers made, the new words' indices.

    ``edit`` is the name of the ``UsdFaceWordEdit`` prim that records it.
    """

    removed: tuple[str, ...]
    added: tuple[str, ...]
    word_indices: tuple[int, ...]
    edit: str = ""


def edits_version(shot: str | os.PathLike[str] | ShotPaths) -> str:
    """The version of a shot's ``edits.usda``: the SHA-256 of its bytes, in hex."""
    paths = shot if isinstance(shot, ShotPaths) else ShotPaths.of(shot)
    try:
        return hashlib.sha256(paths.edits.read_bytes()).hexdigest()
    except OSError as exc:
        raise StageError(f"cannot read the shot's edits ({paths.edits.name}): {exc.strerror}") from exc


@contextlib.contextmanager
def edit_lock(paths: ShotPaths, timeout: float = LOCK_TIMEOUT_S) -> Iterator[None]:
    """Hold the shot's edit lock (``.edits.usda.lock``, released by the OS if the holder dies).

    The lock is re-entrant in a thread: a command that holds it (deriving the
    track again) can save edits, which take it too.
    """
    lock = filelock.FileLock(paths.folder.resolve() / ".edits.usda.lock", is_singleton=True)
    try:
        lock.acquire(timeout=timeout)
    except filelock.Timeout as exc:
        raise EditConflictError(f"another edit of this shot has been saving for over {timeout:g} s; nothing was written, try again") from exc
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
            raise StageError(f"there is no shot in folder {self.paths.folder.name!r}: make one first by speaking or syncing a line")
        self.version = edits_version(self.paths)
        if expected_version is not None and expected_version != self.version:
            raise EditConflictError("the shot's edits changed since it was read (another edit, tab or tool); "
                                    "reload the shot and edit again")
        self.stage = open_shot(self.paths.shot)
        edits = self.stage.GetLayerStack(includeSessionLayers=False)
        matching = [layer for layer in edits if layer.realPath and os.path.samefile(layer.realPath, self.paths.edits)]
        if not matching:
            raise EditError(f"this shot's layers do not include its edits layer ({self.paths.edits.name}); make the shot again")
        self.layer: Sdf.Layer = matching[0]
        # The layer may be cached in this process: drop another editor's unsaved
        # changes and pick up what other processes saved.
        self.layer.Reload(force=self.layer.dirty)
        self.stage.SetEditTarget(Usd.EditTarget(self.layer))
        self._content: bytes | None = None
        self._duration: float | None = None  # read once: no edit changes the line's length
        # The composed track, read again only after the stage changed (an edit, a reload).
        self._composed: ComposedTrack | None = None
        self._listener = Tf.Notice.Register(Usd.Notice.ObjectsChanged, self._stage_changed, self.stage)

    # -- queries -----------------------------------------------------------
    def track(self) -> ComposedTrack:
        """The composed track as it stands with the unsaved edits (read once per change of the stage)."""
        if self._composed is None:
            self._composed = read_track(self.stage, generated_layer=str(self.paths.track.resolve()))
        if self._duration is None:
            self._duration = self._composed.info.duration
        return self._composed

    def _stage_changed(self, notice: Usd.Notice.ObjectsChanged, stage: Usd.Stage) -> None:
        self._composed = None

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
            self._trim_around({name})

    def _check_shown(self, name: str) -> None:
        composed = next(c for c in self.track().markers if c.marker.name == name)
        if not composed.active or composed.marker.reduction == "dropped":
            state = "deleted" if not composed.active else "dropped by the reduction pass"
            raise EditError(f"{name} is {state}, so it takes no room on the track: restore it first to trim its neighbours, "
                            "or retime it without trimming")

    def _trim_around(self, names: Collection[str], markers: Sequence[VisemeMarker] | None = None) -> None:
        """Shorten the shown markers outside ``names`` that overlap the shown markers of ``names``.

        A neighbour that starts first ends where a moved marker starts; one
        that starts under a moved marker starts where it ends; one a moved
        marker would cover entirely is refused. ``markers``: the active
        markers as they stand now, when the caller has them.
        """
        current = self.track().active_markers() if markers is None else markers
        baked = [m for m in current if m.takes_room]
        moved = [m for m in baked if m.name in names]
        if not moved:  # markers that take no room overlap nothing
            return
        for other in baked:
            if other.name in names:
                continue
            start, end = other.start, other.end
            for marker in moved:
                if marker.end <= start + EDGE_TOLERANCE_S or marker.start >= end - EDGE_TOLERANCE_S:
                    continue  # apart, or touching within a rounding error
                if start < marker.start - EDGE_TOLERANCE_S:
                    end = marker.start
                    break
                if end <= marker.end + EDGE_TOLERANCE_S:
                    raise EditError(f"{marker.name} would cover all of {other.name}: delete {other.name} first, "
                                    f"or give {marker.name} less room there")
                start = marker.end
            if (start, end) == (other.start, other.end):
                continue
            prim = self._marker_prim(other.name)
            if start != other.start:
                prim.GetAttribute("start").Set(start)
            prim.GetAttribute("duration").Set(end - start)

    # -- words and groups of markers ---------------------------------------
    def _word_markers(self, index: int, track: ComposedTrack | None = None) -> list[VisemeMarker]:
        """The active markers of word ``index`` (dropped ones included), in start order."""
        composed = track or self.track()
        markers = [c.marker for c in composed.markers if c.active and c.marker.word_index == index]
        if isinstance(index, bool) or not isinstance(index, int) or index < 0 or not markers:
            shown = sorted({c.marker.word_index for c in composed.markers if c.active and c.marker.word_index >= 0})
            known = f"{shown[0]}..{shown[-1]}" if shown else "none"
            raise EditError(f"there is no word {index!r} on the track (its words are numbered {known})")
        return markers

    def word_span(self, index: int) -> tuple[float, float]:
        """The first start and last end of word ``index``'s active, shown (not dropped) markers."""
        return _span_of(self._word_markers(index), index)

    def word_stretch(self, index: int) -> tuple[float, float]:
        """From the previous word's end (or 0) to the next word's start (or the line's end), around word ``index``.

        The neighbours are the other words' active markers (dropped ones
        included, so a dropped phoneme stays with its word); the stretch
        always holds the word's own span, and the silences and inserted
        markers beside it.
        """
        track = self.track()
        return self._stretch(index, track)

    def _stretch(self, index: int, track: ComposedTrack) -> tuple[float, float]:
        start, end = _span_of(self._word_markers(index, track), index)
        others = [c.marker for c in track.markers if c.active and c.marker.word_index >= 0 and c.marker.word_index != index]
        before = [m.end for m in others if m.start < start]
        after = [m.start for m in others if m.start >= start]
        return min(max(before, default=0.0), start), max(min(after, default=track.info.duration), end)

    def move_word(self, index: int, shift: float | None = None, start: float | None = None, trim: bool = False) -> tuple[str, ...]:
        """Move word ``index``'s markers together by ``shift`` seconds, or so that the word starts at ``start``.

        Durations are kept. With ``trim`` the neighbours the word would
        overlap are shortened as :meth:`retime` shortens them; without it an
        overlap is refused by :meth:`save`. Returns the names moved.
        """
        if (shift is None) == (start is None):
            raise EditError("move a word either by a shift or to a start time, not both or neither")
        track = self.track()
        markers = self._word_markers(index, track)
        if start is not None:
            shift = self._check_time("the word's new start", start) - _span_of(markers, index)[0]
        assert shift is not None
        names = tuple(m.name for m in markers)
        self._move(names, shift, trim, track)
        return names

    def move_markers(self, names: Iterable[str], shift: float, trim: bool = False) -> None:
        """Move the markers ``names`` (and only them) by ``shift`` seconds, keeping their durations.

        With ``trim`` the other markers they would overlap are shortened as
        :meth:`retime` shortens them (a marker they would cover entirely is
        refused); without it an overlap is refused by :meth:`save`. Nothing
        moves when one of them would leave the line.
        """
        self._move(tuple(names), shift, trim, self.track())

    def _move(self, names: Sequence[str], shift: float, trim: bool, track: ComposedTrack) -> None:
        """:meth:`move_markers` on ``track``, the composed track as it stands."""
        shift = float(shift)
        if not math.isfinite(shift):
            raise EditError(f"a shift must be a finite number of seconds; got {shift:g}")
        unique = list(dict.fromkeys(names))
        if not unique:
            raise EditError("choose at least one marker to move")
        prims = [self._marker_prim(name) for name in unique]
        wanted = set(unique)
        moved = {c.marker.name: c.marker for c in track.markers if c.marker.name in wanted}
        limit = track.info.duration
        for name in unique:
            marker = moved[name]
            if marker.start + shift < -EDGE_TOLERANCE_S or marker.end + shift > limit + EDGE_TOLERANCE_S:
                raise EditError(f"moving by {shift:+.3f} s would take {name} outside the line (0..{limit:.3f} s); "
                                "move it less far")
        for name, prim in zip(unique, prims):
            moved[name] = replace(moved[name], start=min(max(moved[name].start + shift, 0.0), limit))
            prim.GetAttribute("start").Set(moved[name].start)
        if trim:
            after = sorted((moved.get(m.name, m) for m in track.active_markers()), key=lambda m: m.start)
            self._trim_around(set(unique), after)

    def shift_range(self, t0: float, t1: float, shift: float, trim: bool = False) -> tuple[str, ...]:
        """Move every active marker starting within ``t0``..``t1`` (``t1`` excluded) by ``shift`` seconds.

        Dropped markers in the span move too, so a later restore finds them
        beside their neighbours; deleted ones stay. ``trim`` works as in
        :meth:`move_markers`. Returns the names moved.
        """
        t0, t1 = self._check_time("the span's start", t0), self._check_time("the span's end", t1)
        if t1 <= t0:
            raise EditError(f"the span must end after it starts; got {t0:g}..{t1:g} s")
        track = self.track()
        names = tuple(c.marker.name for c in track.markers if c.active and t0 <= c.marker.start < t1)
        if not names:
            raise EditError(f"no marker starts within {t0:.3f}..{t1:.3f} s; widen the span")
        self._move(names, shift, trim, track)
        return names

    def replace_word(self, index: int, text: str, segments: Sequence[PhonemeSegment],
                     pronunciation: str | Sequence[str] | None = None) -> WordReplacement:
        """Give word ``index``'s stretch (:meth:`word_stretch`) the phones ``segments``, recorded as a word edit.

        ``segments`` are the stretch's phones timed again by the caller, in
        line time (silences may be left out: gaps become silence). Their
        ``word_index`` only groups phones into words: the first word keeps
        ``index``; each further word (one word retyped as several) gets a
        fresh index, the next above every word index the shot has used, in
        the order the words are said (an edit that replaces an earlier one
        gives its further words that one's further indices first). In the edits layer this writes a
        ``UsdFaceWordEdit`` record (``e{n}_edit``, numbered after every
        earlier edit), deactivates the stretch's old markers (the word's, and
        the silences and inserted markers in it), defines the new markers
        (derived with the track's viseme set and reduction level and named
        ``e{n}_`` + the generated name, so they never collide with generated
        markers or an earlier edit's) and overrides the track's transcript.
        An earlier word edit whose stretch lies within this one (the same
        word edited again) is replaced: its record and markers are removed.
        Nothing outside the stretch changes.
        """
        track = self.track()
        start, end = self._stretch(index, track)
        old_text = next((m.word for m in self._word_markers(index, track) if m.word), "")
        edits = read_word_edits(self.stage)
        superseded = [e for e in edits if e.start >= start - EDGE_TOLERANCE_S and e.end <= end + EDGE_TOLERANCE_S]
        reusable = [i for e in superseded for i in dict.fromkeys(p.word_index for p in e.phones) if i >= 0 and i != index]
        used = _used_word_indices(track, read_phones(self.stage), edits)
        phones, indices = _renumbered(_within(segments, start, end), index, reusable, used, text.split())
        spoken = pronunciation if isinstance(pronunciation, str) else " ".join(pronunciation or ())
        edit = WordEdit(self._free_edit_number(edits), index, old_text, " ".join(text.split()), start, end,
                        _filled(phones, start, end), " ".join(spoken.split()))
        markers = self._edit_markers(edit, track)  # checked before anything is changed
        removed = [name for earlier in superseded for name in self._remove_word_edit(earlier)]
        removed += self._deactivate_stretch(index, start, end, track, gone=set(removed))
        write_word_edit(self.layer, edit)
        for marker in markers:
            write_marker(self.layer, marker)
        self._set_transcript(track, index, old_text, edit.new_text)
        return WordReplacement(tuple(dict.fromkeys(removed)), tuple(m.name for m in markers), indices, edit.name)

    def rederive_word_edits(self) -> tuple[str, ...]:
        """Derive every word edit's markers again, after ``track.usda`` was made again (other options).

        The generated layer is read again from disk; each edit (in the order
        they were made) gets markers of the track's viseme set and reduction
        level from its recorded phones, and the generated markers in its
        stretch are deactivated again; a neighbour that now reaches into the
        stretch is trimmed to it. A deactivation left over for a generated
        marker of the edited word that no longer exists is removed. Returns
        the names of the markers made.
        """
        for layer in self.stage.GetLayerStack(includeSessionLayers=False):
            if layer.realPath and os.path.exists(layer.realPath) and os.path.samefile(layer.realPath, self.paths.track):
                layer.Reload(force=True)
        self._duration = None
        made: list[str] = []
        for edit in read_word_edits(self.stage):
            self._remove_word_edit(edit, keep_record=True)
            track = self.track()  # read again: the edit's markers are gone, an earlier edit's deactivations are in
            self._deactivate_stretch(edit.word_index, edit.start, edit.end, track)
            self._drop_stale_deactivations(edit.word_index)
            markers = self._edit_markers(edit, track)
            for marker in markers:
                write_marker(self.layer, marker)
            made += [m.name for m in markers]
            self._trim_around({m.name for m in markers})  # a neighbour the new level lengthened into the stretch
        return tuple(made)

    def _free_edit_number(self, edits: Sequence[WordEdit]) -> int:
        """The next word edit's number: above every earlier one, and no prim's name starting with its prefix."""
        track = self.stage.GetPrimAtPath(TRACK_PRIM)
        names = [child.GetName() for child in track.GetAllChildren()]
        numbers = [number for number in (word_edit_number(name) for name in names) if number is not None]
        number = max([0, *numbers, *(e.number for e in edits)]) + 1
        while any(name.startswith(f"e{number}_") for name in names):
            number += 1
        return number

    def _remove_word_edit(self, edit: WordEdit, keep_record: bool = False) -> list[str]:
        """Take out the markers (and unless ``keep_record`` the record) an earlier word edit defined; their names."""
        track = self.layer.GetPrimAtPath(TRACK_PRIM)
        if track is None:
            return []
        names = [spec.name for spec in track.nameChildren
                 if spec.name.startswith(edit.marker_prefix) and spec.name != edit.name and spec.specifier == Sdf.SpecifierDef]
        for name in names:
            del track.nameChildren[name]
        if not keep_record and edit.name in track.nameChildren:
            del track.nameChildren[edit.name]
        return names

    def _deactivate_stretch(self, index: int, start: float, end: float, track: ComposedTrack,
                            gone: Collection[str] = ()) -> list[str]:
        """Deactivate the active markers of word ``index`` and the unworded ones whose middle is in the stretch.

        ``track`` is the composed track as it stood before; ``gone``, markers taken out since.
        """
        removed = []
        for composed in track.markers:
            marker = composed.marker
            middle = (marker.start + marker.end) / 2
            inside = start - EDGE_TOLERANCE_S <= middle < end + EDGE_TOLERANCE_S
            if marker.name in gone:
                continue
            if composed.active and (marker.word_index == index or (marker.word_index < 0 and inside)):
                self._marker_prim(marker.name).SetActive(False)
                removed.append(marker.name)
        return removed

    def _drop_stale_deactivations(self, index: int) -> None:
        """Remove overs that only deactivate a generated marker of word ``index`` that the track no longer has."""
        track = self.layer.GetPrimAtPath(TRACK_PRIM)
        pattern = re.compile(rf"^w{index:03d}_p[0-9]+(_[0-9]+)?$")
        for spec in list(track.nameChildren) if track is not None else ():
            inert = (spec.specifier == Sdf.SpecifierOver and not spec.properties and not spec.nameChildren
                     and set(spec.ListInfoKeys()) <= {"active", "specifier"} and spec.HasInfo("active") and not spec.active)
            if inert and pattern.match(spec.name) and not self.stage.GetPrimAtPath(spec.path).IsDefined():
                del track.nameChildren[spec.name]

    def _edit_markers(self, edit: WordEdit, track: ComposedTrack) -> list[VisemeMarker]:
        """The markers of a word edit's phones, with the track's viseme set and reduction level, in line time."""
        info = track.info
        shifted = [replace(p, start=p.start - edit.start, end=p.end - edit.start) for p in edit.phones]
        length = edit.end - edit.start
        try:
            local = PhonemeTrack(tuple(shifted), length, "manual", language=info.language)
        except ValueError as exc:
            raise EditError(f"the phones of word edit {edit.name} do not fit its stretch: {exc}") from exc
        markers = []
        for marker in markers_from_phonemes(local, viseme_set=info.viseme_set, reduction=info.reduction):
            begin = edit.start if marker.start <= EDGE_TOLERANCE_S else marker.start + edit.start
            finish = edit.end if abs(marker.end - length) <= EDGE_TOLERANCE_S else marker.end + edit.start
            markers.append(replace(marker, name=edit.marker_prefix + marker.name, start=begin, duration=max(finish - begin, 0.0)))
        return markers

    def _set_transcript(self, track: ComposedTrack, index: int, old: str, new: str) -> None:
        """Override the track's transcript with word ``index`` (``old``) replaced by ``new``."""
        transcript = _replaced_word(track, index, old, new)
        if transcript != track.info.transcript:
            self.stage.GetPrimAtPath(TRACK_PRIM).GetAttribute("transcript").Set(transcript)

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

    def insert_viseme(self, viseme: str, start: float, duration: float, intensity: float = 1.0, name: str | None = None,
                      trim: bool = False, fit: bool = False) -> str:
        """Insert a marker showing ``viseme``; returns its name (the first free ``ins_<viseme>`` unless given).

        With ``trim`` the neighbours it overlaps are shortened as
        :meth:`retime` shortens them. ``fit`` shortens the inserted marker
        to the room there is instead of refusing it: with ``trim``, so that
        the next marker keeps at least ``MIN_DURATION_S``; without, so that
        it ends where the next marker starts. Either way it also ends with
        the line.
        """
        start = self._check_time("start", start)
        if fit:
            duration = self._fitted(start, float(duration), trim)
        marker_name = unique_name(self.stage, f"ins_{viseme}") if name is None else name
        self.insert(VisemeMarker(name=marker_name, viseme=viseme, start=start, duration=duration, phonemes=(), word="",
                                 word_index=-1, intensity=intensity, reduction="inserted", reason="inserted by hand"))
        if trim:
            self._trim_around({marker_name})
        return marker_name

    def _fitted(self, start: float, duration: float, trim: bool) -> float:
        """The longest duration up to ``duration`` that a marker inserted at ``start`` has room for."""
        baked = self.track().shown_markers()
        limit = min(duration, self.duration - start)
        later = [m for m in baked if m.start >= start]
        if later:
            following = min(later, key=lambda m: m.start)
            limit = min(limit, following.end - MIN_DURATION_S - start if trim else following.start - start)
        if not trim and any(m.start < start < m.end for m in baked):
            limit = 0.0  # inside a marker: without trimming there is no room at all
        if limit < MIN_DURATION_S - 1e-9:
            how = "" if trim else ", or let it trim its neighbours"
            raise EditError(f"there is no room for a marker at {start:.3f} s (at least {MIN_DURATION_S:g} s); "
                            f"choose another place{how}")
        return limit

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
                "or one of the face's blend shapes"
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
            raise StageError(f"the content given for the shot's edits ({self.paths.edits.name}) is not a usda layer: {reason}") from exc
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

        ``/Shot/Audio`` follows the audio the track names (a word spoken
        again plays its own file; see :func:`~usdface.usd.shot.follow_track_audio`).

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
                        "the shot's edits changed since it was read (another edit, tab or tool); "
                        "nothing was written: reload the shot and edit again"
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
                follow_track_audio(self.stage, self.paths)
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


def _span_of(markers: Sequence[VisemeMarker], index: int) -> tuple[float, float]:
    shown = [m for m in markers if m.takes_room]
    if not shown:
        raise EditError(f"word {index} has no marker shown on the track (they are dropped or take no time); restore one first")
    return min(m.start for m in shown), max(m.end for m in shown)


def _within(segments: Sequence[PhonemeSegment], start: float, end: float) -> list[PhonemeSegment]:
    """``segments`` in time order, checked to lie in the stretch ``start``..``end`` (clipped to it by a hair)."""
    inside = []
    previous = start
    for segment in sorted(segments, key=lambda s: s.start):
        if not (math.isfinite(segment.start) and math.isfinite(segment.end)) or segment.end < segment.start:
            raise EditError(f"the new phone {segment.phoneme} runs from {segment.start:g} to {segment.end:g} s; "
                            "a phone must end at or after its start")
        if segment.start < start - EDGE_TOLERANCE_S or segment.end > end + EDGE_TOLERANCE_S:
            raise EditError(f"the new phone {segment.phoneme} ({segment.start:.3f}..{segment.end:.3f} s) is outside the word's "
                            f"stretch ({start:.3f}..{end:.3f} s); time the stretch again within it")
        if segment.start < previous - EDGE_TOLERANCE_S:
            raise EditError(f"the new phone {segment.phoneme} starts at {segment.start:.3f} s, before the phone ahead of it ends")
        clipped = replace(segment, start=min(max(segment.start, start), end), end=min(max(segment.end, start), end))
        inside.append(clipped)
        previous = max(previous, clipped.end)
    return inside


def _used_word_indices(track: ComposedTrack, phones: Sequence[PhonemeSegment], edits: Sequence[WordEdit]) -> set[int]:
    """Every word index the shot has used: its markers', its phones', its word edits'."""
    used = {c.marker.word_index for c in track.markers} | {p.word_index for p in phones}
    for edit in edits:
        used |= {edit.word_index} | {p.word_index for p in edit.phones}
    return used


def _renumbered(phones: Sequence[PhonemeSegment], index: int, reusable: Sequence[int], used: Collection[int],
                words: Sequence[str] = ()) -> tuple[list[PhonemeSegment], tuple[int, ...]]:
    """The phones with their words numbered: the first ``index``, the others ``reusable`` then fresh ones; the indices.

    A phone without its word's text takes the text's word in the same place (``words``), when there is one.
    """
    fresh = iter([*reusable, *range(max([index, *used]) + 1, max([index, *used]) + 1 + len(phones))])
    numbers: dict[int, int] = {}
    result = []
    for phone in phones:
        if phone.phoneme == SILENCE or phone.word_index < 0:
            result.append(replace(phone, word="", word_index=-1))
            continue
        if phone.word_index not in numbers:
            numbers[phone.word_index] = next(fresh) if numbers else index
        place = list(numbers).index(phone.word_index)
        word = phone.word or (words[place] if place < len(words) else "")
        result.append(replace(phone, word=word, word_index=numbers[phone.word_index]))
    return result, tuple(numbers.values())


def _filled(phones: Sequence[PhonemeSegment], start: float, end: float) -> tuple[PhonemeSegment, ...]:
    """``phones`` with silence in the gaps between ``start`` and ``end``."""
    shifted = [replace(p, start=p.start - start, end=p.end - start) for p in phones]
    filled = fill_silence(shifted, end - start)
    return tuple(replace(p, start=_snapped(p.start + start, start, end), end=_snapped(p.end + start, start, end)) for p in filled)


def _snapped(value: float, start: float, end: float) -> float:
    """``value``, or the stretch's edge it is within a rounding error of."""
    for edge in (start, end):
        if abs(value - edge) <= EDGE_TOLERANCE_S:
            return edge
    return value


def _replaced_word(track: ComposedTrack, index: int, old: str, new: str) -> str:
    """The track's transcript with word ``index`` (reading ``old``) replaced by ``new``.

    The word is found among the transcript's words by its text, the one
    nearest its place in the line; when the transcript does not hold it
    (a number spelt out, say) the transcript becomes the line's words.
    """
    from ..speech.text import word_spans

    firsts: dict[int, tuple[float, str]] = {}
    for composed in track.markers:
        marker = composed.marker
        if composed.active and marker.word_index >= 0 and marker.word_index not in firsts:
            firsts[marker.word_index] = (marker.start, marker.word)
    order = sorted(firsts, key=lambda i: firsts[i][0])
    transcript = track.info.transcript
    spans = word_spans(transcript, track.info.language)
    place = order.index(index) if index in order else 0
    matches = [k for k, (_, _, word) in enumerate(spans) if word.casefold() == old.casefold()]
    if not matches:
        return " ".join(part for part in (new if i == index else firsts[i][1] for i in order) if part)
    low, high, _ = spans[min(matches, key=lambda k: abs(k - place))]
    before, after = transcript[:low], transcript[high:]
    if new:
        return before + new + after
    return " ".join(part for part in (before.rstrip(), after.lstrip()) if part)
