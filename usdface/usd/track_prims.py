"""Viseme markers and expression keys as USD prims, written and read back.

The generated track layer (``track.usda``) defines ``/Shot/VisemeTrack``
(a ``UsdFaceVisemeTrack``) with one ``UsdFaceVisemeMarker`` child per
marker and one ``UsdFaceExpressionKey`` per generated expression key. The
track prim is authored with the Sdf API and its children are written as USDA
text (:mod:`usdface.usd.usda_text`), since a long line has thousands of them;
edits author markers with Sdf (:func:`write_marker`). :func:`read_track` reads
the *composed* result back, after a person's overrides, and reports edits
whose marker no longer exists.
"""

from __future__ import annotations

import dataclasses
import math
import os
import struct
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import get_args

from pxr import Sdf, Usd

from .. import schema
from ..errors import StageError
from ..expressions import ExpressionKey, Origin
from ..track import DEFAULT_LANGUAGE
from ..visemes.markers import ReductionState, VisemeMarker
from . import usda_text
from .layers import save_layer, save_layer_text
from .shot import SHOT_PRIM, TRACK_PRIM

REDUCTION_TOKENS = ("first", "second", "third", "fourth")
#: The values a marker's ``reduction`` and an expression key's ``origin`` may hold.
_REDUCTION_STATES: tuple[ReductionState, ...] = get_args(ReductionState)
_ORIGINS: tuple[Origin, ...] = get_args(Origin)


def reduction_token(level: int) -> str:
    """The schema token of reduction level 1-4.

    >>> reduction_token(3)
    'third'
    """
    if level not in (1, 2, 3, 4):
        raise ValueError(f"reduction level must be 1-4; got {level}")
    return REDUCTION_TOKENS[level - 1]


@dataclass(frozen=True)
class TrackInfo:
    """The attributes of the track prim: how the markers were made and are baked.

    ``language`` is the espeak-ng code of the language spoken; a track prim
    without one (a shot made before tracks had a language) reads as English.
    """

    viseme_set: str
    reduction: int
    source: str
    engine: str = ""
    transcript: str = ""
    audio: str = ""
    duration: float = 0.0
    interpolation: str = "linear"
    modifier: float = 1.0
    level_articulation: bool = True
    language: str = DEFAULT_LANGUAGE


@dataclass(frozen=True)
class Orphan:
    """An edit whose marker is no longer on the generated track."""

    name: str
    path: str
    layers: tuple[str, ...]


@dataclass(frozen=True)
class ComposedMarker:
    """A marker as the composed stage sees it, with where it was edited."""

    marker: VisemeMarker
    active: bool
    edited_in: tuple[str, ...] = ()


@dataclass(frozen=True)
class ComposedTrack:
    """Everything under the composed ``/Shot/VisemeTrack``."""

    info: TrackInfo
    markers: tuple[ComposedMarker, ...]
    expressions: tuple[ExpressionKey, ...]
    orphans: tuple[Orphan, ...] = field(default=())

    def active_markers(self) -> list[VisemeMarker]:
        """Markers that are not deleted, in start order."""
        return sorted((c.marker for c in self.markers if c.active), key=lambda m: m.start)


_TRACK_ATTRIBUTES = (
    ("visemeSet", Sdf.ValueTypeNames.Token, "viseme_set"),
    ("source", Sdf.ValueTypeNames.Token, "source"),
    ("engine", Sdf.ValueTypeNames.String, "engine"),
    ("transcript", Sdf.ValueTypeNames.String, "transcript"),
    ("language", Sdf.ValueTypeNames.Token, "language"),
    ("duration", Sdf.ValueTypeNames.Double, "duration"),
    ("interpolation", Sdf.ValueTypeNames.Token, "interpolation"),
    ("modifier", Sdf.ValueTypeNames.Float, "modifier"),
    ("levelArticulation", Sdf.ValueTypeNames.Bool, "level_articulation"),
)


def _define(layer: Sdf.Layer, path: Sdf.Path, type_name: str) -> Sdf.PrimSpec:
    spec = Sdf.CreatePrimInLayer(layer, path)
    spec.specifier = Sdf.SpecifierDef
    spec.typeName = type_name
    return spec


def _set(spec: Sdf.PrimSpec, name: str, type_name: Sdf.ValueTypeName, value: object, uniform: bool = False) -> None:
    variability = Sdf.VariabilityUniform if uniform else Sdf.VariabilityVarying
    Sdf.AttributeSpec(spec, name, type_name, variability).default = value


# (attribute, value type, field) of a marker and of an expression key, in the
# name order Sdf writes attributes in.
_MARKER_ATTRIBUTES = (
    ("duration", Sdf.ValueTypeNames.Double, "duration"),
    ("intensity", Sdf.ValueTypeNames.Float, "intensity"),
    ("phonemes", Sdf.ValueTypeNames.TokenArray, "phonemes"),
    ("reason", Sdf.ValueTypeNames.String, "reason"),
    ("reduction", Sdf.ValueTypeNames.Token, "reduction"),
    ("start", Sdf.ValueTypeNames.Double, "start"),
    ("viseme", Sdf.ValueTypeNames.Token, "viseme"),
    ("word", Sdf.ValueTypeNames.String, "word"),
    ("wordIndex", Sdf.ValueTypeNames.Int, "word_index"),
)
_KEY_ATTRIBUTES = (
    ("duration", Sdf.ValueTypeNames.Double, "duration"),
    ("expression", Sdf.ValueTypeNames.Token, "expression"),
    ("origin", Sdf.ValueTypeNames.Token, "origin"),
    ("ramp", Sdf.ValueTypeNames.Double, "ramp"),
    ("start", Sdf.ValueTypeNames.Double, "start"),
    ("weight", Sdf.ValueTypeNames.Float, "weight"),
)


def write_track_layer(
    path: str | os.PathLike[str],
    info: TrackInfo,
    markers: Sequence[VisemeMarker],
    expressions: Iterable[ExpressionKey] = (),
) -> Path:
    """Write the generated track layer (replacing any previous one atomically).

    The track prim is authored with Sdf; its marker and key prims are
    formatted as USDA text (:mod:`usdface.usd.usda_text`), which is much
    quicker for thousands of them and reads back to the same values.
    """
    expressions = list(expressions)
    _check_names(markers, expressions)
    layer = Sdf.Layer.CreateAnonymous(".usda")
    layer.comment = "Generated by usdface: regenerated on every run. Put edits in edits.usda."
    with Sdf.ChangeBlock():
        Sdf.CreatePrimInLayer(layer, SHOT_PRIM)
        track = _define(layer, TRACK_PRIM, schema.VISEME_TRACK)
        for name, type_name, field_name in _TRACK_ATTRIBUTES:
            _set(track, name, type_name, getattr(info, field_name), uniform=True)
        _set(track, "reductionLevel", Sdf.ValueTypeNames.Token, reduction_token(info.reduction), uniform=True)
        if info.audio:
            _set(track, "audio", Sdf.ValueTypeNames.Asset, Sdf.AssetPath(info.audio), uniform=True)
    children = [_prim_text(schema.VISEME_MARKER, marker, _MARKER_ATTRIBUTES) for marker in markers]
    children += [_prim_text(schema.EXPRESSION_KEY, key, _KEY_ATTRIBUTES) for key in expressions]
    text = usda_text.with_children(layer.ExportToString(), children)
    if text is not None:
        return save_layer_text(text, path)
    with Sdf.ChangeBlock():  # a USD whose writer lays the text out otherwise: author every prim with Sdf
        for marker in markers:
            write_marker(layer, marker)
        for key in expressions:
            write_expression_key(layer, key)
    return save_layer(layer, path)


def _check_names(markers: Sequence[VisemeMarker], expressions: Sequence[ExpressionKey]) -> None:
    seen: set[str] = set()
    for marker in markers:
        if marker.name in seen:
            raise StageError(f"two markers are named {marker.name}")
        seen.add(marker.name)
    for key in expressions:
        if key.name in seen:
            raise StageError(f"an expression key and a marker are both named {key.name}")
        seen.add(key.name)


def _prim_text(type_name: str, record: VisemeMarker | ExpressionKey, attributes: Sequence[tuple[str, Sdf.ValueTypeName, str]]) -> str:
    values = [(name, str(value_type), getattr(record, field_name)) for name, value_type, field_name in attributes]
    return usda_text.prim_text(type_name, record.name, values, depth=2)


def _define_with(layer: Sdf.Layer, type_name: str, record: VisemeMarker | ExpressionKey,
                 attributes: Sequence[tuple[str, Sdf.ValueTypeName, str]]) -> Sdf.PrimSpec:
    spec = _define(layer, TRACK_PRIM.AppendChild(record.name), type_name)
    for name, value_type, field_name in attributes:
        _set(spec, name, value_type, getattr(record, field_name))
    return spec


def write_marker(layer: Sdf.Layer, marker: VisemeMarker) -> Sdf.PrimSpec:
    """Define ``marker`` as a ``UsdFaceVisemeMarker`` prim under the track in ``layer``."""
    return _define_with(layer, schema.VISEME_MARKER, marker, _MARKER_ATTRIBUTES)


def write_expression_key(layer: Sdf.Layer, key: ExpressionKey) -> Sdf.PrimSpec:
    """Define ``key`` as a ``UsdFaceExpressionKey`` prim under the track in ``layer``."""
    return _define_with(layer, schema.EXPRESSION_KEY, key, _KEY_ATTRIBUTES)


def _get(prim: Usd.Prim, name: str) -> object:
    return prim.GetAttribute(name).Get()


def _wrong_value(prim: Usd.Prim, name: str, value: object, expected: str) -> StageError:
    """The error for an attribute whose composed value is not what the schema says."""
    attribute = prim.GetAttribute(name)
    layers = [spec.layer.realPath or spec.layer.identifier for spec in attribute.GetPropertyStack()] if attribute else []
    where = f" (set in {layers[0]})" if layers else ""
    return StageError(f"{prim.GetPath()}.{name} is {value!r}{where}: expected {expected}; fix or remove that opinion")


def _number(prim: Usd.Prim, name: str, expected: str = "a number") -> float:
    value = _get(prim, name)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _wrong_value(prim, name, value, expected)
    return float(value)


def _integer(prim: Usd.Prim, name: str) -> int:
    value = _get(prim, name)
    if isinstance(value, bool) or not isinstance(value, int):
        raise _wrong_value(prim, name, value, "an integer")
    return value


def _text(prim: Usd.Prim, name: str) -> str:
    value = _get(prim, name)
    if value is None:
        return ""
    if not isinstance(value, str):
        raise _wrong_value(prim, name, value, "a token or string")
    return value


def _read_info(track: Usd.Prim) -> TrackInfo:
    level_token = _text(track, "reductionLevel")
    if level_token not in REDUCTION_TOKENS:
        raise _wrong_value(track, "reductionLevel", level_token, f"one of {', '.join(REDUCTION_TOKENS)}")
    audio = _get(track, "audio")
    articulation = _get(track, "levelArticulation")
    if not isinstance(articulation, bool):
        raise _wrong_value(track, "levelArticulation", articulation, "a bool")
    return TrackInfo(
        viseme_set=_text(track, "visemeSet"),
        reduction=REDUCTION_TOKENS.index(level_token) + 1,
        source=_text(track, "source"),
        engine=_text(track, "engine"),
        transcript=_text(track, "transcript"),
        audio=audio.path if isinstance(audio, Sdf.AssetPath) else "",
        duration=_duration(track),
        interpolation=_text(track, "interpolation"),
        modifier=_number(track, "modifier"),
        level_articulation=articulation,
        language=_text(track, "language") or DEFAULT_LANGUAGE,
    )


# The longest line a track may describe, in seconds (a day; recordings are limited to 3 hours).
MAX_TRACK_SECONDS = 86_400.0


def _duration(track: Usd.Prim) -> float:
    value = _number(track, "duration", "the line's length in seconds")
    if not (math.isfinite(value) and 0.0 < value <= MAX_TRACK_SECONDS):
        raise _wrong_value(track, "duration", value, f"the line's length in seconds, within 0..{MAX_TRACK_SECONDS:g}")
    return value


def read_marker(prim: Usd.Prim) -> VisemeMarker:
    """The composed values of one marker prim (:class:`StageError` for a value of the wrong type)."""
    phonemes = _get(prim, "phonemes") or ()
    if isinstance(phonemes, str) or not isinstance(phonemes, Iterable):
        raise _wrong_value(prim, "phonemes", phonemes, "a token array")
    tokens = tuple(phonemes)
    if not all(isinstance(p, str) for p in tokens):
        raise _wrong_value(prim, "phonemes", phonemes, "a token array")
    reduction = _text(prim, "reduction")
    if reduction not in _REDUCTION_STATES:
        raise _wrong_value(prim, "reduction", reduction, f"one of {', '.join(_REDUCTION_STATES)}")
    return VisemeMarker(
        name=prim.GetName(),
        viseme=_text(prim, "viseme"),
        start=_number(prim, "start", "a time in seconds"),
        duration=_number(prim, "duration", "a duration in seconds"),
        phonemes=tokens,
        word=_text(prim, "word"),
        word_index=_integer(prim, "wordIndex"),
        intensity=_number(prim, "intensity", "a number within 0..1"),
        reduction=reduction,
        reason=_text(prim, "reason"),
    )


def read_expression_key(prim: Usd.Prim) -> ExpressionKey:
    """The composed values of one expression-key prim (:class:`StageError` for a value of the wrong type)."""
    origin = _text(prim, "origin")
    if origin not in _ORIGINS:
        raise _wrong_value(prim, "origin", origin, f"one of {', '.join(_ORIGINS)}")
    return ExpressionKey(
        name=prim.GetName(),
        expression=_text(prim, "expression"),
        start=_number(prim, "start", "a time in seconds"),
        duration=_number(prim, "duration", "a duration in seconds"),
        weight=_number(prim, "weight", "a weight within 0..1"),
        ramp=_number(prim, "ramp", "a ramp time in seconds"),
        origin=origin,
    )


def _layers_with_opinions(prim: Usd.Prim, exclude: str | None) -> tuple[str, ...]:
    names = []
    for spec in prim.GetPrimStack():
        identifier = spec.layer.realPath or spec.layer.identifier
        if identifier != exclude and identifier not in names:
            names.append(identifier)
    return tuple(names)


def as_stored(marker: VisemeMarker) -> VisemeMarker:
    """``marker`` with the values a read of its prim gives back (``intensity`` is a float32 attribute).

    >>> as_stored(VisemeMarker("w000_p00", "AA", 0.0, 0.1, intensity=0.7)).intensity
    0.699999988079071
    """
    stored = struct.unpack("f", struct.pack("f", marker.intensity))[0]
    return marker if stored == marker.intensity else dataclasses.replace(marker, intensity=stored)


def read_track(stage: Usd.Stage, generated_layer: str | None = None,
               written: Mapping[str, VisemeMarker] | None = None) -> ComposedTrack:
    """The composed track: markers (deleted ones flagged), expression keys, orphans.

    ``generated_layer`` (the real path of track.usda) is left out of each
    marker's ``edited_in`` so only a person's layers are listed there.
    ``written`` holds the markers just written to that layer, as
    :func:`as_stored` gives them: one that no other layer has an opinion on
    is taken from there instead of being read back.
    """
    track = stage.GetPrimAtPath(TRACK_PRIM)
    if not track or track.GetTypeName() != schema.VISEME_TRACK:
        raise StageError(f"no {schema.VISEME_TRACK} at {TRACK_PRIM} in {stage.GetRootLayer().identifier}")
    markers: list[ComposedMarker] = []
    expressions: list[ExpressionKey] = []
    orphans: list[Orphan] = []
    for prim in track.GetFilteredChildren(Usd.PrimAllPrimsPredicate):
        type_name = prim.GetTypeName()
        if not prim.IsDefined() or not type_name:
            orphans.append(Orphan(prim.GetName(), str(prim.GetPath()), _layers_with_opinions(prim, None)))
        elif type_name == schema.VISEME_MARKER:
            edited = _layers_with_opinions(prim, generated_layer)
            known = written.get(prim.GetName()) if written and generated_layer and not edited else None
            markers.append(ComposedMarker(read_marker(prim) if known is None else known, prim.IsActive(), edited))
        elif type_name == schema.EXPRESSION_KEY and prim.IsActive():
            expressions.append(read_expression_key(prim))
    markers.sort(key=lambda c: (c.marker.start, c.marker.name))
    expressions.sort(key=lambda k: (k.start, k.name))
    return ComposedTrack(_read_info(track), tuple(markers), tuple(expressions), tuple(orphans))
