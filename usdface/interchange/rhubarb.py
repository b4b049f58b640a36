"""Rhubarb Lip Sync results: TSV, JSON and XML mouth cues (shapes A-F, extended G, H, X).

The three layouts follow Rhubarb's README ("Output formats"):

- TSV: one ``start<TAB>shape`` line per cue, times in seconds with two
  decimals, and a closing line ``end<TAB>X`` at the end of the recording;
- JSON: ``{"metadata": {"soundFile", "duration"}, "mouthCues": [{"start", "end", "value"}]}``;
- XML: ``<rhubarbResult><metadata><soundFile/><duration/></metadata>``
  ``<mouthCues><mouthCue start end>shape</mouthCue>...</mouthCues></rhubarbResult>``.

Times are centiseconds (Rhubarb's time base). Without the extended shapes
(``extended=""``) Rhubarb's documented stand-ins are written: G as B, H as C,
X as A. Importing gives markers of the ``rhubarb`` viseme set.
"""

from __future__ import annotations

import json
import os
import xml.etree.ElementTree as ElementTree
from pathlib import Path

from ..errors import InputFileError
from ..textfile import read_text_file
from ..visemes import sets
from .model import Cue, ImportedTrack, ShotTrack, fill_rest, markers_from_cues, merge_repeats

SET = "rhubarb"
TIME_BASE = 0.01
BASIC_SHAPES = "ABCDEF"
EXTENDED_SHAPES = "GHX"
#: Rhubarb's stand-in for each extended shape when it is not used.
STAND_INS = {"G": "B", "H": "C", "X": "A"}


def _shapes(track: ShotTrack, extended: str) -> list[Cue]:
    unknown = set(extended) - set(EXTENDED_SHAPES)
    if unknown:
        raise InputFileError(f"Rhubarb extended shapes are {', '.join(EXTENDED_SHAPES)}; got {''.join(sorted(unknown))}")
    cues = []
    for cue in track.cues(SET):
        value = cue.viseme if cue.viseme in BASIC_SHAPES or cue.viseme in extended else STAND_INS[cue.viseme]
        cues.append(Cue(round(cue.start, 2), round(cue.end, 2), value))
    return [cue for cue in merge_repeats(cues) if cue.end > cue.start]


def to_tsv(track: ShotTrack, extended: str = EXTENDED_SHAPES) -> str:
    """The TSV result of the track."""
    cues = _shapes(track, extended)
    closing = "X" if "X" in extended else "A"
    lines = [f"{cue.start:.2f}\t{cue.viseme}" for cue in cues]
    lines.append(f"{(cues[-1].end if cues else round(track.duration, 2)):.2f}\t{closing}")
    return "\n".join(lines) + "\n"


def to_json(track: ShotTrack, extended: str = EXTENDED_SHAPES) -> str:
    """The JSON result of the track (Rhubarb's layout, two-decimal times)."""
    cues = _shapes(track, extended)
    document = {
        "metadata": {"soundFile": str(track.audio.resolve()) if track.audio else "", "duration": round(track.duration, 2)},
        "mouthCues": [{"start": cue.start, "end": cue.end, "value": cue.viseme} for cue in cues],
    }
    return json.dumps(document, indent=2) + "\n"


def to_xml(track: ShotTrack, extended: str = EXTENDED_SHAPES) -> str:
    """The XML result of the track."""
    root = ElementTree.Element("rhubarbResult")
    metadata = ElementTree.SubElement(root, "metadata")
    ElementTree.SubElement(metadata, "soundFile").text = str(track.audio.resolve()) if track.audio else ""
    ElementTree.SubElement(metadata, "duration").text = f"{track.duration:.2f}"
    cues_element = ElementTree.SubElement(root, "mouthCues")
    for cue in _shapes(track, extended):
        element = ElementTree.SubElement(cues_element, "mouthCue", start=f"{cue.start:.2f}", end=f"{cue.end:.2f}")
        element.text = cue.viseme
    ElementTree.indent(root)
    return '<?xml version="1.0" encoding="utf-8"?>\n' + ElementTree.tostring(root, encoding="unicode") + "\n"


def _shape(value: object, where: str) -> str:
    shape = str(value).strip().upper()
    if shape not in sets.viseme_set(SET).visemes:
        raise InputFileError(f"{where}: {value!r} is not a Rhubarb mouth shape (A-H, X)")
    return shape


def _number(value: object, where: str) -> float:
    try:
        return float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputFileError(f"{where}: {value!r} is not a time in seconds") from None


def _imported(path: Path, cues: list[Cue], duration: float | None, sound: str, name: str) -> ImportedTrack:
    for previous, cue in zip(cues, cues[1:]):
        if cue.start < previous.start:
            raise InputFileError(f"{path}: mouth cues are not in time order ({previous.start:.2f} s then {cue.start:.2f} s)")
    end = max([duration or 0.0, *(cue.end for cue in cues)])
    rest = sets.viseme_set(SET).rest
    audio = None
    if sound:
        candidate = (path.parent / sound) if not os.path.isabs(sound) else Path(sound)
        audio = candidate if candidate.is_file() else None
    return ImportedTrack(name, end, SET, markers_from_cues(fill_rest(cues, rest, end), rest), audio=audio)


def read_tsv(path: Path) -> ImportedTrack:
    """Rhubarb TSV cues (the closing line ends the last cue)."""
    rows = []
    for number, line in enumerate(read_text_file(path).splitlines(), 1):
        if not line.strip():
            continue
        fields = line.split("\t")
        if len(fields) != 2:
            raise InputFileError(f"{path}:{number}: expected 'time<TAB>shape', got {line!r}")
        rows.append((_number(fields[0], f"{path}:{number}"), _shape(fields[1], f"{path}:{number}")))
    if not rows:
        raise InputFileError(f"{path} holds no mouth cues")
    cues = [Cue(start, end, shape) for (start, shape), (end, _) in zip(rows, rows[1:])]
    return _imported(path, cues, rows[-1][0], "", "rhubarb-tsv")


def read_json(path: Path) -> ImportedTrack:
    """Rhubarb JSON cues."""
    try:
        document = json.loads(read_text_file(path))
        entries = document["mouthCues"]
        metadata = document.get("metadata", {})
    except (ValueError, RecursionError, KeyError, TypeError, AttributeError) as exc:
        raise InputFileError(f"{path} is not Rhubarb JSON (needs a 'mouthCues' list): {exc}") from None
    if not isinstance(entries, list):
        raise InputFileError(f"{path}: 'mouthCues' is {type(entries).__name__}, not a list of cues")
    if not isinstance(metadata, dict):
        raise InputFileError(f"{path}: 'metadata' is {type(metadata).__name__}, not an object")
    cues = []
    for number, entry in enumerate(entries):
        where = f"{path}: mouthCues[{number}]"
        if not isinstance(entry, dict):
            raise InputFileError(f"{where} is not an object")
        cues.append(Cue(_number(entry.get("start"), where), _number(entry.get("end"), where), _shape(entry.get("value"), where)))
    duration = _number(metadata["duration"], f"{path}: metadata") if "duration" in metadata else None
    return _imported(path, cues, duration, str(metadata.get("soundFile") or ""), "rhubarb-json")


def read_xml(path: Path) -> ImportedTrack:
    """Rhubarb XML cues."""
    try:
        root = ElementTree.parse(path).getroot()
    except ElementTree.ParseError as exc:
        raise InputFileError(f"{path} is not XML: {exc}") from None
    if root.tag != "rhubarbResult":
        raise InputFileError(f"{path}: the root element is <{root.tag}>, not <rhubarbResult>")
    cues = []
    for number, element in enumerate(root.iterfind("mouthCues/mouthCue")):
        where = f"{path}: mouthCue {number + 1}"
        cues.append(Cue(_number(element.get("start"), where), _number(element.get("end"), where), _shape(element.text, where)))
    duration_text = root.findtext("metadata/duration")
    duration = _number(duration_text, f"{path}: duration") if duration_text else None
    return _imported(path, cues, duration, (root.findtext("metadata/soundFile") or "").strip(), "rhubarb-xml")


def export_tsv(shot: Path) -> bytes:
    """The TSV result of a shot."""
    return to_tsv(ShotTrack.from_shot(shot)).encode()


def export_json(shot: Path) -> bytes:
    """The JSON result of a shot."""
    return to_json(ShotTrack.from_shot(shot)).encode()


def export_xml(shot: Path) -> bytes:
    """The XML result of a shot."""
    return to_xml(ShotTrack.from_shot(shot)).encode()
