"""The studio's edit actions: one JSON request becomes ShotEditor calls on one editor.

An action is a JSON object with ``"type"`` and its fields (times in seconds)::

    {"type": "retime", "marker": "w001_p00", "start": 0.52, "duration": 0.1, "trim": true}
    {"type": "delete", "marker": "w002_p01"}          {"type": "restore", "marker": "w002_p01"}
    {"type": "replace", "marker": "w003_p00", "viseme": "MBP"}
    {"type": "intensity", "marker": "w003_p00", "value": 0.5}
    {"type": "insert", "viseme": "AA", "start": 1.2, "duration": 0.15, "trim": true}
    {"type": "expression", "expression": "smileClosed", "start": 0.5, "duration": 1.5, "weight": 1.0}
    {"type": "moveExpression", "key": "key_smileClosed", "start": 0.8}
    {"type": "deleteExpression", "key": "key_smileClosed"}

A request names markers and keys only, never files. Fields are strictly
typed: numbers are JSON numbers (finite, within a float), ``trim`` is a JSON
boolean. Malformed requests raise :class:`~usdface.errors.EditError`; the
editor raises the rest (a duration under ``MIN_DURATION_S``, a ramp longer
than the line, ...).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

from ..errors import EditError
from ..usd.edits import DEFAULT_RAMP_S, ShotEditor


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
        raise EditError(f"{action.get('type')} needs {field!r} as a finite number; got {_shown(value)}")
    return number


def _flag(action: Mapping[str, Any], field: str) -> bool:
    value = action.get(field, False)
    if not isinstance(value, bool):
        raise EditError(f"{action.get('type')} needs {field!r} as true or false; got {_shown(value)}")
    return value


def _shown(value: object) -> str:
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
    trim = _flag(action, "trim")
    name = editor.insert_viseme(_text(action, "viseme"), _number(action, "start"), _number(action, "duration"),
                                intensity=_number(action, "intensity", 1.0))
    if trim:
        editor.retime(name, trim=True)
    return f"insert {name}"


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
    "deleteExpression": _delete_expression,
}


def apply_action(editor: ShotEditor, action: Mapping[str, Any]) -> str:
    """Apply one action to ``editor`` (unsaved); returns a short label for the history."""
    if not isinstance(action, Mapping) or action.get("type") not in ACTIONS:
        raise EditError(f"unknown edit action; expected a type among {', '.join(ACTIONS)}")
    return ACTIONS[action["type"]](editor, action)
