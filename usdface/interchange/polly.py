"""Amazon Polly speech marks (JSON lines) with viseme and word marks (import).

Polly's ``SpeechMarkTypes`` ``viseme`` and ``word`` give one JSON object per
line: ``{"time": 125, "type": "viseme", "value": "k"}`` and
``{"time": 6, "type": "word", "start": 0, "end": 4, "value": "Mary"}``,
``time`` in milliseconds from the start of the audio. ``sentence`` and
``ssml`` marks are skipped. Each viseme holds until the next viseme mark,
and the last one ends the line; a viseme belongs to the word whose mark
precedes it (silence belongs to none). Imported as ``polly`` markers (the
viseme ``@`` is usdface's ``schwa``).
"""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import InputFileError, VisemeSetError
from ..textfile import read_text_file
from ..visemes import sets
from .model import Cue, ImportedTrack, fill_rest, markers_from_cues

SET = "polly"


def read_marks(path: Path) -> ImportedTrack:
    """The viseme markers (with words) of a Polly speech-marks file."""
    viseme_set = sets.viseme_set(SET)
    visemes: list[tuple[float, str]] = []
    words: list[tuple[float, str]] = []
    for number, line in enumerate(read_text_file(path).splitlines(), 1):
        if not line.strip():
            continue
        where = f"{path}:{number}"
        try:
            mark = json.loads(line)
        except (ValueError, RecursionError) as exc:  # not JSON, an integer of thousands of digits, nesting too deep
            raise InputFileError(f"{where} is not a JSON speech mark: {exc}") from None
        if not isinstance(mark, dict) or not isinstance(mark.get("time"), (int, float)) or "value" not in mark:
            raise InputFileError(f"{where}: a speech mark needs a numeric 'time', a 'type' and a 'value'")
        seconds = float(mark["time"]) / 1000.0
        if mark.get("type") == "viseme":
            try:
                visemes.append((seconds, viseme_set.from_native(str(mark["value"]))))
            except VisemeSetError:
                raise InputFileError(f"{where}: {mark['value']!r} is not a Polly viseme") from None
        elif mark.get("type") == "word":
            words.append((seconds, str(mark["value"])))
    if not visemes:
        raise InputFileError(f"{path} has no viseme marks (request SpeechMarkTypes viseme)")
    visemes.sort(key=lambda v: v[0])
    duration = visemes[-1][0]
    cues = []
    for (start, viseme), (end, _) in zip(visemes, visemes[1:]):
        if end <= start:
            continue
        index = max((i for i, (time, _) in enumerate(words) if time <= start + 1e-9), default=-1)
        if viseme == viseme_set.rest or index < 0:
            cues.append(Cue(start, end, viseme))
        else:
            cues.append(Cue(start, end, viseme, words[index][1], index))
    transcript = " ".join(text for _, text in words)
    return ImportedTrack("polly", duration, SET, markers_from_cues(fill_rest(cues, viseme_set.rest, duration), viseme_set.rest), transcript=transcript)
