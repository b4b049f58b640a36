"""Azure AI Speech viseme events, saved as a JSON list (import).

The Speech SDK raises one ``VisemeReceived`` event per viseme with
``AudioOffset`` (in ticks of 100 ns) and ``VisemeId`` (0-21, the SAPI 5
viseme numbers, 0 = silence). A recorded stream is a JSON list of objects
with those two fields (``audioOffset``/``visemeId`` in the JavaScript SDK's
spelling are read too)::

    [{"AudioOffset": 500000, "VisemeId": 0}, {"AudioOffset": 1000000, "VisemeId": 21}, ...]

Each viseme holds until the next event; the last one marks the end of the
line. Imported as ``sapi22`` markers (``sapi00`` .. ``sapi21``); the events
carry no words.
"""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import InputFileError
from ..textfile import read_text_file
from ..visemes import sets
from .model import Cue, ImportedTrack, fill_rest, markers_from_cues

SET = "sapi22"
TICKS_PER_SECOND = 10_000_000


def _field(entry: dict, names: tuple[str, ...], where: str) -> int:
    for name in names:
        if name in entry:
            value = entry[name]
            if isinstance(value, bool) or not isinstance(value, (int, float)) or value < 0:
                raise InputFileError(f"{where}: {name} must be a non-negative number, got {value!r}")
            return int(value)
    raise InputFileError(f"{where}: needs {names[0]}")


def read_events(path: Path) -> ImportedTrack:
    """The viseme markers of an Azure viseme-event list."""
    try:
        events = json.loads(read_text_file(path))
    except (ValueError, RecursionError) as exc:  # not JSON, an integer of thousands of digits, nesting too deep
        raise InputFileError(f"{path} is not JSON: {exc}") from None
    if not isinstance(events, list) or not events:
        raise InputFileError(f"{path} must hold a non-empty JSON list of viseme events")
    timed = []
    for number, entry in enumerate(events):
        where = f"{path}: event {number}"
        if not isinstance(entry, dict):
            raise InputFileError(f"{where} is not an object")
        offset = _field(entry, ("AudioOffset", "audioOffset"), where)
        viseme = _field(entry, ("VisemeId", "visemeId"), where)
        if viseme > 21:
            raise InputFileError(f"{where}: VisemeId {viseme} is not 0-21")
        timed.append((offset / TICKS_PER_SECOND, f"sapi{viseme:02d}"))
    for (earlier, _), (later, _) in zip(timed, timed[1:]):
        if later < earlier:
            raise InputFileError(f"{path}: events are not in time order ({earlier:.4f} s then {later:.4f} s)")
    duration = timed[-1][0]
    cues = [Cue(start, end, viseme) for (start, viseme), (end, _) in zip(timed, timed[1:]) if end > start]
    rest = sets.viseme_set(SET).rest
    return ImportedTrack("azure", duration, SET, markers_from_cues(fill_rest(cues, rest, duration), rest))
