"""What adapters convert: a shot's composed track (to export) and an imported track (from a file).

:class:`ShotTrack` is read once from a shot (the person's edits applied) and
handed to every exporter; :func:`ShotTrack.cues` gives the baked markers in
another viseme set with repeats merged and gaps filled with rest, which is
what the viseme-per-interval formats (Rhubarb, Papagayo, MOHO) store.
:class:`ImportedTrack` is what every importer returns: viseme markers in one
of usdface's sets, or a :class:`~usdface.track.PhonemeTrack` for formats that
carry phonemes.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from ..track import DEFAULT_LANGUAGE, PhonemeTrack
from ..usd.bake import check_markers
from ..usd.shot import ShotPaths, open_shot
from ..usd.track_prims import read_track
from ..visemes import sets
from ..visemes.markers import VisemeMarker

#: Cues shorter than this (seconds) are dropped when converting between time bases.
MIN_CUE = 1e-6


@dataclass(frozen=True)
class Cue:
    """One viseme (of some set) from ``start`` to ``end`` seconds."""

    start: float
    end: float
    viseme: str
    word: str = ""
    word_index: int = -1
    phonemes: tuple[str, ...] = ()


@dataclass(frozen=True)
class Word:
    """One word of the line, ``index`` counting from 0."""

    text: str
    start: float
    end: float
    index: int


@dataclass(frozen=True)
class ShotTrack:
    """A shot's composed track as exporters need it (``language``: the espeak-ng code of the language spoken)."""

    folder: Path
    viseme_set: str
    markers: tuple[VisemeMarker, ...]  # baked markers (active, not dropped), in time order
    all_markers: tuple[VisemeMarker, ...]  # active markers, dropped ones included
    fps: float
    duration: float
    transcript: str
    audio: Path | None
    language: str = DEFAULT_LANGUAGE

    @classmethod
    def from_shot(cls, shot: str | os.PathLike[str]) -> ShotTrack:
        """Read the composed track of the shot at ``shot`` (folder or ``shot.usda``)."""
        paths = ShotPaths.of(shot)
        stage = open_shot(paths.shot)
        composed = read_track(stage, generated_layer=str(paths.track.resolve()))
        audio = (paths.folder / composed.info.audio) if composed.info.audio else None
        return cls(
            paths.folder,
            composed.info.viseme_set,
            tuple(check_markers(composed)),
            tuple(composed.active_markers()),
            float(stage.GetTimeCodesPerSecond()),
            composed.info.duration,
            composed.info.transcript,
            audio,
            composed.info.language,
        )

    def cues(self, to_set: str) -> list[Cue]:
        """The baked markers as ``to_set`` visemes: repeats merged, gaps filled with its rest viseme."""
        target = sets.viseme_set(to_set)
        converted = [
            Cue(m.start, m.end, sets.convert(m.viseme, self.viseme_set, target), m.word, m.word_index, m.phonemes)
            for m in self.markers
        ]
        return fill_rest(merge_repeats(converted), target.rest, self.duration)

    def words(self) -> list[Word]:
        """The words in time order, each spanning its markers (dropped ones included).

        Spans never overlap: a word moved by hand onto a neighbour's dropped
        marker starts where the word before it ends (and a word left no time
        is left out). Words a word edit added have higher indices than the
        words after them, so the order is by time, not by index.
        """
        spans: dict[int, list[float | str]] = {}
        for marker in self.all_markers:
            if marker.word_index < 0 or not marker.word:
                continue
            span = spans.setdefault(marker.word_index, [marker.word, marker.start, marker.end])
            span[1] = min(float(span[1]), marker.start)
            span[2] = max(float(span[2]), marker.end)
        words: list[Word] = []
        for index, (text, start, end) in sorted(spans.items(), key=lambda item: (float(item[1][1]), item[0])):
            start = max(float(start), words[-1].end) if words else float(start)
            if float(end) - start > 1e-6:
                words.append(Word(str(text), start, float(end), index))
        return words


@dataclass(frozen=True)
class ImportedTrack:
    """What an importer read: viseme ``markers`` of ``viseme_set``, or ``phonemes``.

    ``duration`` is the length the file covers (its last cue's end, or the
    length it states); ``fps`` the frame rate it counts in, when it has one;
    ``audio`` the sound file it names, when that file exists.
    """

    format: str
    duration: float
    viseme_set: str | None = None
    markers: tuple[VisemeMarker, ...] = ()
    phonemes: PhonemeTrack | None = None
    fps: float | None = None
    audio: Path | None = None
    transcript: str = ""


def merge_repeats(cues: Sequence[Cue]) -> list[Cue]:
    """Consecutive touching cues of the same viseme and word become one."""
    merged: list[Cue] = []
    for cue in cues:
        previous = merged[-1] if merged else None
        if (
            previous is not None
            and previous.viseme == cue.viseme
            and previous.word_index == cue.word_index
            and abs(previous.end - cue.start) < MIN_CUE
        ):
            merged[-1] = Cue(previous.start, cue.end, cue.viseme, previous.word, previous.word_index, previous.phonemes + cue.phonemes)
        else:
            merged.append(cue)
    return merged


def fill_rest(cues: Sequence[Cue], rest: str, duration: float) -> list[Cue]:
    """``cues`` with ``rest`` cues in every gap and up to ``duration``; rest cues merged."""
    filled: list[Cue] = []
    cursor = 0.0
    for cue in sorted(cues, key=lambda c: c.start):
        if cue.start - cursor > MIN_CUE:
            filled.append(Cue(cursor, cue.start, rest))
        if cue.end - max(cue.start, cursor) > MIN_CUE:
            filled.append(Cue(max(cue.start, cursor), cue.end, cue.viseme, cue.word, cue.word_index, cue.phonemes))
            cursor = cue.end
    if duration - cursor > MIN_CUE:
        filled.append(Cue(cursor, duration, rest))
    return merge_repeats(filled)


def markers_from_cues(cues: Sequence[Cue], rest: str) -> tuple[VisemeMarker, ...]:
    """Viseme markers named like usdface's own (``w003_p01``, ``sil_w003``; ``c0004`` without a word)."""
    markers: list[VisemeMarker] = []
    positions: dict[int, int] = {}
    anchor = "start"
    seen: dict[str, int] = {}
    for number, cue in enumerate(cues):
        if cue.viseme == rest:
            name = f"sil_{anchor}"
        elif cue.word_index >= 0:
            position = positions.get(cue.word_index, 0)
            positions[cue.word_index] = position + 1
            name, anchor = f"w{cue.word_index:03d}_p{position:02d}", f"w{cue.word_index:03d}"
        else:
            name = anchor = f"c{number:04d}"
        seen[name] = seen.get(name, 0) + 1
        if seen[name] > 1:
            name = f"{name}_{seen[name]}"
        markers.append(
            VisemeMarker(
                name=name, viseme=cue.viseme, start=cue.start, duration=max(cue.end - cue.start, 0.0),
                phonemes=cue.phonemes, word=cue.word if cue.viseme != rest else "",
                word_index=cue.word_index if cue.viseme != rest else -1,
            )
        )
    return tuple(markers)


def cues_of(markers: Sequence[VisemeMarker]) -> list[Cue]:
    """Markers back as cues (for comparing and re-exporting imported tracks)."""
    return [Cue(m.start, m.end, m.viseme, m.word, m.word_index, m.phonemes) for m in markers]
