"""The studio's edit actions: one JSON request becomes ShotEditor calls on one editor.

An action is a JSON object with ``"type"`` and its fields (times in seconds)::

    {"type": "retime", "marker": "w001_p00", "start": 0.52, "duration": 0.1, "trim": true}
    {"type": "delete", "marker": "w002_p01"}          {"type": "restore", "marker": "w002_p01"}
    {"type": "replace", "marker": "w003_p00", "viseme": "MBP"}
    {"type": "intensity", "marker": "w003_p00", "value": 0.5}
    {"type": "insert", "viseme": "AA", "start": 1.2, "duration": 0.15, "trim": true, "fit": true}
    {"type": "expression", "expression": "smileClosed", "start": 0.5, "duration": 1.5, "weight": 1.0}
    {"type": "moveExpression", "key": "key_smileClosed", "start": 0.8}
    {"type": "deleteExpression", "key": "key_smileClosed"}
    {"type": "retypeWord", "word": 3, "text": "Tsak"}   {"type": "retypeWord", "word": 3, "phonemes": "T S AA K"}
    {"type": "moveWord", "word": 3, "shift": 0.04, "trim": true}     (or "start": 1.25 instead of "shift")
    {"type": "moveMarkers", "markers": ["w001_p00", "w001_p01"], "shift": -0.02, "trim": true}
    {"type": "shiftRange", "from": 1.0, "to": 2.0, "shift": 0.05, "trim": true}
    {"type": "paste", "start": 1.5, "trim": true,
     "markers": [{"viseme": "MBP", "offset": 0.0, "duration": 0.08, "intensity": 1.0}, ...]}

and one action on the shot's files rather than its edits (:data:`SHOT_ACTIONS`)::

    {"type": "options", "reduction": 2, "interpolation": "cohen_massaro", "modifier": 0.8, "visemes": "fd10"}

A request names markers and keys only, never files. Fields are strictly
typed: numbers are JSON numbers (finite, within a float), a word index a
JSON integer, ``trim`` and ``fit`` JSON booleans, marker lists JSON arrays of
names. Malformed requests raise :class:`~usdface.errors.EditError`; the
editor raises the rest (a duration under ``MIN_DURATION_S``, a ramp longer
than the line, ...).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import EditError
from ..usd.edits import DEFAULT_RAMP_S, ShotEditor
from ..visemes.reduction import LEVEL_SETS

# The longest word text or pronunciation, the most markers one request moves, and the most it pastes
# (each pasted marker is one insert, checked against the whole track).
MAX_TEXT = 200
MAX_ITEMS = 2_000
MAX_PASTE = 200


def _text(action: Mapping[str, Any], field: str) -> str:
    value = action.get(field)
    if not isinstance(value, str) or not value:
        raise EditError(f"{action.get('type')} needs {field!r} as a non-empty string")
    return value


def _number(action: Mapping[str, Any], field: str, default: float | None = None) -> float:
    value = action.get(field, default)
    try:
        number = float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else math.nan
    except OverflowError:  # an integer of hundreds of digits
        number = math.inf
    if not math.isfinite(number):
        raise EditError(f"{action.get('type')} needs {field!r} as a finite number; got {_shown_value(value)}")
    return number


def _flag(action: Mapping[str, Any], field: str) -> bool:
    value = action.get(field, False)
    if not isinstance(value, bool):
        raise EditError(f"{action.get('type')} needs {field!r} as true or false; got {_shown_value(value)}")
    return value


def _shown_value(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 40 else f"{text[:40]}..."


def _optional(action: Mapping[str, Any], field: str) -> float | None:
    return None if action.get(field) is None else _number(action, field)


def _retime(editor: ShotEditor, action: Mapping[str, Any]) -> str:
    name = _text(action, "marker")
    start, duration = _optional(action, "start"), _optional(action, "duration")
    if start is None and duration is None:
        raise EditError("retime needs a start and/or a duration")
    editor.retime(name, start=start, duration=duration, trim=_flag(action, "trim"))
    return f"retime {name}"


def _delete(editor: ShotEditor, action: Mapping[str, Any]) -> str:
    name = _text(action, "marker")
    editor.delete(name)
    return f"delete {name}"


def _restore(editor: ShotEditor, action: Mapping[str, Any]) -> str:
    name = _text(action, "marker")
    editor.restore(name)
    return f"restore {name}"


def _replace(editor: ShotEditor, action: Mapping[str, Any]) -> str:
    name, viseme = _text(action, "marker"), _text(action, "viseme")
    editor.replace_viseme(name, viseme)
    return f"replace {name} with {viseme}"


def _intensity(editor: ShotEditor, action: Mapping[str, Any]) -> str:
    name = _text(action, "marker")
    editor.set_intensity(name, _number(action, "value"))
    return f"intensity of {name}"


def _insert(editor: ShotEditor, action: Mapping[str, Any]) -> str:
    trim, fit = _flag(action, "trim"), _flag(action, "fit")
    name = editor.insert_viseme(_text(action, "viseme"), _number(action, "start"), _number(action, "duration"),
                                intensity=_number(action, "intensity", 1.0), trim=trim, fit=fit)
    return f"insert {name}"


def _index(action: Mapping[str, Any], field: str) -> int:
    value = action.get(field)
    if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value < 1_000_000:
        raise EditError(f"{action.get('type')} needs {field!r} as a word index (an integer >= 0); got {_shown_value(value)}")
    return value


def _optional_text(action: Mapping[str, Any], field: str) -> str | None:
    value = action.get(field)
    if value is None:
        return None
    if not isinstance(value, str) or not value.strip() or len(value) > MAX_TEXT:
        raise EditError(f"{action.get('type')} needs {field!r} as a non-empty string of at most {MAX_TEXT} characters")
    return value.strip()


def _names(action: Mapping[str, Any], field: str) -> list[str]:
    value = action.get(field)
    if not isinstance(value, list) or not 0 < len(value) <= MAX_ITEMS or not all(isinstance(n, str) and n for n in value):
        raise EditError(f"{action.get('type')} needs {field!r} as a list of 1 to {MAX_ITEMS} marker names")
    if len(set(value)) != len(value):
        raise EditError(f"{action.get('type')} names a marker twice in {field!r}")
    return value


def _retype_word(editor: ShotEditor, action: Mapping[str, Any]) -> str:
    from ..rework import retype_word

    index = _index(action, "word")
    text, phonemes = _optional_text(action, "text"), _optional_text(action, "phonemes")
    if text is None and phonemes is None:
        raise EditError("retypeWord needs the new 'text' of the word, its 'phonemes', or both")
    retype_word(editor, index, text=text, phonemes=phonemes)
    return f"retype word {index}"


def _move_word(editor: ShotEditor, action: Mapping[str, Any]) -> str:
    index = _index(action, "word")
    shift, start = _optional(action, "shift"), _optional(action, "start")
    if (shift is None) == (start is None):
        raise EditError("moveWord needs either a 'shift' or a 'start' (in seconds)")
    trim = _flag(action, "trim")
    editor.move_word(index, shift=shift, start=start, trim=trim)
    return f"move word {index}"


def _move_markers(editor: ShotEditor, action: Mapping[str, Any]) -> str:
    names, shift, trim = _names(action, "markers"), _number(action, "shift"), _flag(action, "trim")
    editor.move_markers(names, shift, trim=trim)
    return f"move {len(names)} marker{'s' if len(names) != 1 else ''}"


def _shift_range(editor: ShotEditor, action: Mapping[str, Any]) -> str:
    start, end = _number(action, "from"), _number(action, "to")
    if end <= start:
        raise EditError(f"shiftRange needs 'to' after 'from'; got {start:g} .. {end:g} s")
    shift, trim = _number(action, "shift"), _flag(action, "trim")
    editor.shift_range(start, end, shift, trim=trim)
    return f"shift {start:.3f}..{end:.3f} s"


def _paste(editor: ShotEditor, action: Mapping[str, Any]) -> str:
    """New markers at ``start`` + each one's offset; with trim they replace what lies under them.

    With ``trim`` the shown markers wholly within the pasted span are deleted
    and the ones across its ends are trimmed (the first one's end, the last
    one's start); without, an overlap is refused.
    """
    start, trim = _number(action, "start"), _flag(action, "trim")
    copied = action.get("markers")
    if not isinstance(copied, list) or not 0 < len(copied) <= MAX_PASTE or not all(isinstance(c, Mapping) for c in copied):
        raise EditError(f"paste needs 'markers' as a list of 1 to {MAX_PASTE} objects with viseme, offset and duration")
    fields = [{**c, "type": "paste"} for c in copied]
    pasted = [(_text(c, "viseme"), start + _number(c, "offset"), _number(c, "duration"), _number(c, "intensity", 1.0)) for c in fields]
    if trim:
        begin, end = min(at for _, at, _, _ in pasted), max(at + length for _, at, length, _ in pasted)
        for other in editor.track().shown_markers():
            if begin <= other.start and other.start + other.duration <= end:
                editor.delete(other.name)
    for viseme, at, length, intensity in sorted(pasted, key=lambda p: p[1]):
        editor.insert_viseme(viseme, at, length, intensity=intensity, trim=trim)
    return f"paste {len(pasted)} marker{'s' if len(pasted) != 1 else ''}"


def _expression(editor: ShotEditor, action: Mapping[str, Any]) -> str:
    name = editor.add_expression_key(_text(action, "expression"), _number(action, "start"), _number(action, "duration"),
                                     weight=_number(action, "weight", 1.0), ramp=_number(action, "ramp", DEFAULT_RAMP_S))
    return f"add {name}"


def _move_expression(editor: ShotEditor, action: Mapping[str, Any]) -> str:
    name = _text(action, "key")
    start, duration = _optional(action, "start"), _optional(action, "duration")
    if start is None and duration is None:
        raise EditError("moveExpression needs a start and/or a duration")
    editor.retime_expression(name, start=start, duration=duration)
    return f"move {name}"


def _delete_expression(editor: ShotEditor, action: Mapping[str, Any]) -> str:
    name = _text(action, "key")
    editor.delete_expression(name)
    return f"delete {name}"


ACTIONS: dict[str, Callable[[ShotEditor, Mapping[str, Any]], str]] = {
    "retime": _retime, "delete": _delete, "restore": _restore, "replace": _replace, "intensity": _intensity,
    "insert": _insert, "expression": _expression, "moveExpression": _move_expression,
    "deleteExpression": _delete_expression, "retypeWord": _retype_word, "moveWord": _move_word,
    "moveMarkers": _move_markers, "shiftRange": _shift_range, "paste": _paste,
}


def apply_action(editor: ShotEditor, action: Mapping[str, Any]) -> str:
    """Apply one action to ``editor`` (unsaved); returns a short label for the history."""
    if not isinstance(action, Mapping) or action.get("type") not in ACTIONS:
        raise EditError(f"unknown edit action; expected a type among {', '.join([*ACTIONS, *SHOT_ACTIONS])}")
    return ACTIONS[action["type"]](editor, action)


@dataclass(frozen=True)
class Options:
    """The derivation options an ``options`` action sets; None keeps the shot's own."""

    reduction: int | None = None
    interpolation: str | None = None
    modifier: float | None = None
    visemes: str | None = None


def parse_options(action: Mapping[str, Any]) -> Options:
    """The typed fields of an ``options`` action, each checked against what the shot pipeline knows."""
    from ..interpolation import interpolators
    from ..visemes import viseme_sets

    reduction = action.get("reduction")
    if reduction is not None and (not isinstance(reduction, int) or isinstance(reduction, bool) or reduction not in LEVEL_SETS):
        raise EditError(f"options needs 'reduction' as a level {min(LEVEL_SETS)} to {max(LEVEL_SETS)}; got {_shown_value(reduction)}")
    modifier = _optional(action, "modifier")
    if modifier is not None and not 0.0 <= modifier <= 1.0:
        raise EditError(f"options needs 'modifier' within 0..1; got {modifier:g}")
    chosen = Options(reduction, _one_of(action, "interpolation", interpolators()), modifier, _one_of(action, "visemes", viseme_sets()))
    if chosen == Options():
        raise EditError("options needs at least one of reduction, interpolation, modifier and visemes")
    return chosen


def _one_of(action: Mapping[str, Any], field: str, known: Sequence[str]) -> str | None:
    value = action.get(field)
    if value is not None and (not isinstance(value, str) or value not in known):
        raise EditError(f"options needs {field!r} as one of {', '.join(known)}; got {_shown_value(value)}")
    return value


def rederive_shot(shot: Path, action: Mapping[str, Any], version: str) -> tuple[str, tuple[str, ...]]:
    """Derive and bake the track again with an ``options`` action's options; returns a label and notes for the person.

    The notes are the derivation's warnings and the edits that no longer apply (kept in edits.usda, not shown).
    """
    from ..rework import rederive

    chosen = parse_options(action)
    result = rederive(shot, reduction=chosen.reduction, interpolation=chosen.interpolation, modifier=chosen.modifier,
                      visemes=chosen.visemes, expected_version=version)
    changed = ", ".join(f"{k} {v}" for k, v in vars(chosen).items() if v is not None)
    orphans = [o.name for o in result.orphans]
    kept = [f"{len(orphans)} edit(s) no longer apply and are kept, not shown: {', '.join(orphans)}"] if orphans else []
    return f"options: {changed}", (*result.warnings, *kept)


# Actions on the shot's files (track.usda and edits.usda together) rather than on an editor.
SHOT_ACTIONS: dict[str, Callable[[Path, Mapping[str, Any], str], tuple[str, tuple[str, ...]]]] = {"options": rederive_shot}
