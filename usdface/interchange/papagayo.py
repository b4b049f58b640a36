"""Papagayo / Papagayo-NG lip-sync documents (``.pgo``).

The layout is the one Papagayo's ``LipsyncDoc`` saves (one value per line,
tab-indented by level)::

    lipsync version 1
    <sound file>
    <fps>
    <sound duration in frames>
    <number of voices>
    \\t<voice name>
    \\t<voice text, newlines written as |>
    \\t<number of phrases>
    \\t\\t<phrase text>
    \\t\\t<start frame>
    \\t\\t<end frame>
    \\t\\t<number of words>
    \\t\\t\\t<word> <start frame> <end frame> <number of phonemes>
    \\t\\t\\t\\t<frame> <phoneme>

Frames count from 0 at the file's fps; a word's end frame is its last frame
(inclusive), and each phoneme holds from its frame to the next phoneme's, the
last to the word's end. Outside words the mouth is at rest. Phonemes are
Papagayo's Preston Blair mouths (AI, E, O, U, WQ, L, MBP, FV, etc, rest),
imported as ``preston_blair`` markers; a document in Papagayo-NG's CMU
phoneme set is imported as phonemes. Only the first voice is read. Export
writes one voice and a phrase per run of words without a pause.
"""

from __future__ import annotations

import logging
from pathlib import Path

from ..errors import InputFileError, PhonemeError
from ..phonemes import from_cmu
from ..track import PhonemeSegment, PhonemeTrack, fill_silence
from ..visemes import sets
from .captions import PAUSE, joined
from .model import Cue, ImportedTrack, ShotTrack, Word, fill_rest, markers_from_cues

log = logging.getLogger(__name__)

SET = "preston_blair"
HEADER = "lipsync version 1"


def _word_phonemes(track: ShotTrack, word: Word, fps: float, first: int, last: int) -> list[tuple[int, str]]:
    """(frame, Preston Blair mouth) of the word's baked markers, frames rising within the word."""
    phonemes: list[tuple[int, str]] = []
    for marker in track.markers:
        if marker.word_index != word.index:
            continue
        frame = min(max(round(marker.start * fps), first), last)
        mouth = sets.convert(marker.viseme, track.viseme_set, SET)
        if phonemes and frame == phonemes[-1][0]:
            phonemes[-1] = (frame, mouth)  # the earlier marker lasted under a frame
            if len(phonemes) > 1 and phonemes[-2][1] == mouth:
                phonemes.pop()
        elif not phonemes or phonemes[-1][1] != mouth:
            phonemes.append((frame, mouth))
    return phonemes or [(first, "etc")]


def to_pgo(track: ShotTrack, sound: str = "") -> str:
    """The Papagayo document of the track at the shot's fps."""
    fps = track.fps
    words = track.words()
    phrases: list[list[Word]] = []
    for word in words:
        if not phrases or word.start - phrases[-1][-1].end >= PAUSE:
            phrases.append([word])
        else:
            phrases[-1].append(word)
    text = track.transcript or joined([w.text for w in words])
    lines = [HEADER, sound or (str(track.audio.resolve()) if track.audio else ""), f"{fps:g}", str(round(track.duration * fps)), "1"]
    lines += ["\tVoice 1", "\t" + text.replace("\n", "|"), f"\t{len(phrases)}"]
    for phrase in phrases:
        spans = []
        for word in phrase:
            first = round(word.start * fps)
            last = max(first, round(word.end * fps) - 1)
            spans.append((word, first, last))
        lines += ["\t\t" + joined([w.text for w in phrase]), f"\t\t{spans[0][1]}", f"\t\t{spans[-1][2]}", f"\t\t{len(phrase)}"]
        for word, first, last in spans:
            phonemes = _word_phonemes(track, word, fps, first, last)
            lines.append(f"\t\t\t{word.text.replace(' ', '_')} {first} {last} {len(phonemes)}")
            lines += [f"\t\t\t\t{frame} {mouth}" for frame, mouth in phonemes]
    return "\n".join(lines) + "\n"


def export_pgo(shot: Path) -> bytes:
    """The registry's exporter."""
    return to_pgo(ShotTrack.from_shot(shot)).encode()


class _Lines:
    def __init__(self, path: Path) -> None:
        self.path = path
        self.lines = [line.strip() for line in path.read_text(encoding="utf-8-sig", errors="replace").splitlines()]
        self.number = 0

    def next(self, what: str) -> str:
        if self.number >= len(self.lines):
            raise InputFileError(f"{self.path} ends early: expected {what}")
        self.number += 1
        return self.lines[self.number - 1]

    def integer(self, what: str, text: str | None = None) -> int:
        value = self.next(what) if text is None else text
        try:
            return int(float(value))
        except ValueError:
            raise InputFileError(f"{self.path}:{self.number}: expected {what}, got {value!r}") from None


def read_pgo(path: Path) -> ImportedTrack:
    """The first voice of a Papagayo document: Preston Blair markers, or phonemes for the CMU set."""
    lines = _Lines(path)
    if lines.next("the header").lower() != HEADER:
        raise InputFileError(f"{path} is not a Papagayo document (first line is not '{HEADER}')")
    sound = lines.next("the sound file")
    try:
        fps = float(lines.next("the frame rate"))
    except ValueError:
        raise InputFileError(f"{path}:3: the frame rate is not a number") from None
    if fps <= 0:
        raise InputFileError(f"{path}:3: the frame rate must be positive")
    duration_frames = lines.integer("the duration in frames")
    voices = lines.integer("the number of voices")
    if voices < 1:
        raise InputFileError(f"{path} has no voices")
    if voices > 1:
        log.warning("%s has %d voices; only the first is imported", path, voices)
    lines.next("the voice name")
    text = lines.next("the voice text").replace("|", " ")
    entries: list[tuple[str, int, int, int, list[tuple[int, str]]]] = []
    for _ in range(lines.integer("the number of phrases")):
        lines.next("the phrase text")
        lines.integer("the phrase start frame")
        lines.integer("the phrase end frame")
        for _ in range(lines.integer("the number of words")):
            fields = lines.next("a word line").split()
            if len(fields) != 4:
                raise InputFileError(f"{path}:{lines.number}: expected 'word start end count', got {' '.join(fields)!r}")
            first, last, count = (lines.integer("a frame number", f) for f in fields[1:])
            phonemes = []
            for _ in range(count):
                parts = lines.next("a phoneme line").split()
                if len(parts) != 2:
                    raise InputFileError(f"{path}:{lines.number}: expected 'frame phoneme', got {' '.join(parts)!r}")
                phonemes.append((lines.integer("a phoneme frame", parts[0]), parts[1]))
            entries.append((fields[0], first, last, len(entries), sorted(phonemes)))

    duration = max([duration_frames / fps, *((last + 1) / fps for _, _, last, _, _ in entries)])
    sound_path = Path(sound) if Path(sound).is_absolute() else path.parent / sound
    audio = sound_path if sound and sound_path.is_file() else None
    mouths = set(sets.viseme_set(SET).visemes)
    names = {name for *_, phonemes in entries for _, name in phonemes}
    if names <= mouths:
        cues = []
        for word, _first, last, index, phonemes in entries:
            for number, (frame, mouth) in enumerate(phonemes):
                end = phonemes[number + 1][0] if number + 1 < len(phonemes) else last + 1
                if end > frame:
                    cues.append(Cue(frame / fps, end / fps, mouth, word, index))
        rest = sets.viseme_set(SET).rest
        return ImportedTrack("papagayo", duration, SET, markers_from_cues(fill_rest(cues, rest, duration), rest), fps=fps, audio=audio, transcript=text)
    segments = []
    try:
        for word, _first, last, index, phonemes in entries:
            for number, (frame, name) in enumerate(phonemes):
                end = phonemes[number + 1][0] if number + 1 < len(phonemes) else last + 1
                if name.lower() == "rest" or end <= frame:
                    continue
                phoneme, stress = from_cmu(name)
                segments.append(PhonemeSegment(phoneme, frame / fps, end / fps, word, index, stress))
    except PhonemeError:
        unknown = sorted(names - mouths)
        raise InputFileError(f"{path}: phonemes {', '.join(unknown[:5])} are neither Preston Blair mouths nor CMU phonemes") from None
    track = PhonemeTrack(fill_silence(segments, duration), duration, "manual", "papagayo", text)
    return ImportedTrack("papagayo", duration, phonemes=track, fps=fps, audio=audio, transcript=text)
