"""Viseme markers, expression keys and phones as USD prims, written and read back.

The generated track layer (``track.usda``) defines ``/Shot/VisemeTrack``
(a ``UsdFaceVisemeTrack``) with one ``UsdFaceVisemeMarker`` child per
marker and one ``UsdFaceExpressionKey`` per generated expression key; the
track prim also holds the line's timed phones as parallel arrays
(``phones``, ``phoneStarts`` ...). The track prim is authored with the Sdf API
and its children are written as USDA text (:mod:`usdface.usd.usda_text`),
since a long line has thousands of them; edits author markers with Sdf
(:func:`write_marker`). A person's correction of a word is a
``UsdFaceWordEdit`` child (:func:`write_word_edit`) whose phones replace the
generated ones inside its stretch (:func:`read_phones`). :func:`read_track`
reads the *composed* result back, after a person's overrides, and reports
edits whose marker no longer exists.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import struct
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, get_args

from pxr import Sdf, Usd

from .. import schema
from ..errors import StageError
from ..expressions import ExpressionKey, Origin
from ..track import DEFAULT_LANGUAGE, PhonemeSegment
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
    ``lexicon`` is the CMU-dictionary text of the lexicon entries the line
    used (empty when it used none).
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
    lexicon: str = ""


@dataclass(frozen=True)
class WordEdit:
    """A ``UsdFaceWordEdit``: a word retyped or re-pronounced, and the phones of its stretch timed again.

    ``phones`` (in line time, within ``start``..``end``) replace the generated
    phones inside the stretch; ``number`` orders the edits (they apply in
    that order) and names the prim and its markers (:func:`word_edit_name`).
    """

    number: int
    word_index: int
    old_text: str
    new_text: str
    start: float
    end: float
    phones: tuple[PhonemeSegment, ...] = ()
    pronunciation: str = ""

    @property
    def name(self) -> str:
        return word_edit_name(self.number)

    @property
    def marker_prefix(self) -> str:
        """What the names of the markers this edit made start with (``e3_``)."""
        return f"e{self.number}_"


def word_edit_name(number: int) -> str:
    """The prim name of word edit ``number``; its markers' names start with ``e{number}_``.

    >>> word_edit_name(3)
    'e3_edit'
    """
    return f"e{number}_edit"


_WORD_EDIT_NAME = re.compile(r"^e([0-9]+)_edit$")


def word_edit_number(name: str) -> int | None:
    """The number in a word edit's prim name (None for a name not made by :func:`word_edit_name`)."""
    match = _WORD_EDIT_NAME.match(name)
    return int(match.group(1)) if match else None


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

    def shown_markers(self) -> list[VisemeMarker]:
        """Markers that take room on the track (active, not dropped, held for some time), in start order."""
        return [m for m in self.active_markers() if m.takes_room]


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
    ("lexicon", Sdf.ValueTypeNames.String, "lexicon"),
)
# (attribute, value type, field of PhonemeSegment) of the parallel phone arrays
# on the track prim and on a word edit.
_PHONE_ARRAYS = (
    ("phones", Sdf.ValueTypeNames.TokenArray, "phoneme"),
    ("phoneStarts", Sdf.ValueTypeNames.DoubleArray, "start"),
    ("phoneEnds", Sdf.ValueTypeNames.DoubleArray, "end"),
    ("phoneWords", Sdf.ValueTypeNames.StringArray, "word"),
    ("phoneWordIndices", Sdf.ValueTypeNames.IntArray, "word_index"),
    ("phoneStresses", Sdf.ValueTypeNames.IntArray, "stress"),
    ("phoneConfidences", Sdf.ValueTypeNames.FloatArray, "confidence"),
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
    ("confidence", Sdf.ValueTypeNames.Float, "confidence"),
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
    phones: Sequence[PhonemeSegment] = (),
) -> Path:
    """Write the generated track layer (replacing any previous one atomically).

    The track prim is authored with Sdf, ``phones`` (the line's timed phones,
    silences included) as its parallel phone arrays; its marker and key
    prims are formatted as USDA text (:mod:`usdface.usd.usda_text`), which is
    much quicker for thousands of them and reads back to the same values.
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
        if phones:
            _set_phones(track, phones, uniform=True)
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


def _set_phones(spec: Sdf.PrimSpec, phones: Sequence[PhonemeSegment], uniform: bool = False) -> None:
    """Author ``phones`` as the parallel phone arrays of ``spec`` (one array value per attribute)."""
    for name, type_name, field_name in _PHONE_ARRAYS:
        _set(spec, name, type_name, type_name.type.pythonClass([getattr(p, field_name) for p in phones]), uniform)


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


_WORD_EDIT_ATTRIBUTES = (
    ("end", Sdf.ValueTypeNames.Double, "end"),
    ("newText", Sdf.ValueTypeNames.String, "new_text"),
    ("oldText", Sdf.ValueTypeNames.String, "old_text"),
    ("pronunciation", Sdf.ValueTypeNames.String, "pronunciation"),
    ("start", Sdf.ValueTypeNames.Double, "start"),
    ("wordIndex", Sdf.ValueTypeNames.Int, "word_index"),
)


def write_word_edit(layer: Sdf.Layer, edit: WordEdit) -> Sdf.PrimSpec:
    """Define ``edit`` as a ``UsdFaceWordEdit`` prim under the track in ``layer``."""
    spec = _define(layer, TRACK_PRIM.AppendChild(edit.name), schema.WORD_EDIT)
    for name, value_type, field_name in _WORD_EDIT_ATTRIBUTES:
        _set(spec, name, value_type, getattr(edit, field_name))
    _set_phones(spec, edit.phones)
    return spec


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
        lexicon=_text(track, "lexicon"),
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
        confidence=_number(prim, "confidence", "a number within 0..1"),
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


def _float32(value: float) -> float:
    return float(struct.unpack("f", struct.pack("f", value))[0])


def as_stored(marker: VisemeMarker) -> VisemeMarker:
    """``marker`` with the values a read of its prim gives back (``intensity`` and ``confidence`` are float32 attributes).

    >>> as_stored(VisemeMarker("w000_p00", "AA", 0.0, 0.1, intensity=0.7)).intensity
    0.699999988079071
    """
    intensity, confidence = _float32(marker.intensity), _float32(marker.confidence)
    if intensity == marker.intensity and confidence == marker.confidence:
        return marker
    return dataclasses.replace(marker, intensity=intensity, confidence=confidence)


def read_track(stage: Usd.Stage, generated_layer: str | None = None,
               written: Mapping[str, VisemeMarker] | None = None) -> ComposedTrack:
    """The composed track: markers (deleted ones flagged), expression keys, orphans.

    ``generated_layer`` (the real path of track.usda) is left out of each
    marker's ``edited_in`` so only a person's layers are listed there.
    ``written`` holds the markers just written to that layer, as
    :func:`as_stored` gives them: one that no other layer has an opinion on
    is taken from there instead of being read back.
    """
    track = _track_prim(stage)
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
        # a UsdFaceWordEdit is neither a marker nor an orphan: read_word_edits reads it
    markers.sort(key=lambda c: (c.marker.start, c.marker.name))
    expressions.sort(key=lambda k: (k.start, k.name))
    return ComposedTrack(_read_info(track), tuple(markers), tuple(expressions), tuple(orphans))


def _phone_arrays(prim: Usd.Prim) -> tuple[PhonemeSegment, ...]:
    """The phones a prim's parallel phone arrays hold (:class:`StageError` when they are not parallel)."""
    columns: list[Sequence[Any]] = []
    for name, _, _ in _PHONE_ARRAYS:
        value = _get(prim, name)
        columns.append(() if value is None else value)  # type: ignore[arg-type]
    count = len(columns[0])
    if any(len(column) != count for column in columns):
        lengths = ", ".join(f"{name} {len(column)}" for (name, _, _), column in zip(_PHONE_ARRAYS, columns))
        raise StageError(f"{prim.GetPath()}: the phone arrays must be as long as each other; got {lengths}")
    phonemes, starts, ends, words, indices, stresses, confidences = columns
    return tuple(
        PhonemeSegment(str(phonemes[i]), float(starts[i]), float(ends[i]), str(words[i]), int(indices[i]),
                       int(stresses[i]), float(confidences[i]))
        for i in range(count)
    )


def _track_prim(stage: Usd.Stage) -> Usd.Prim:
    track = stage.GetPrimAtPath(TRACK_PRIM)
    if not track or track.GetTypeName() != schema.VISEME_TRACK:
        raise StageError(f"no {schema.VISEME_TRACK} at {TRACK_PRIM} in {stage.GetRootLayer().identifier}")
    return track


def read_word_edit(prim: Usd.Prim) -> WordEdit:
    """The composed values of one ``UsdFaceWordEdit`` prim."""
    number = word_edit_number(prim.GetName())
    if number is None:
        raise StageError(f"{prim.GetPath()}: a word edit's name must be e<number>_edit")
    start, end = _number(prim, "start", "a time in seconds"), _number(prim, "end", "a time in seconds")
    if not end >= start:
        raise _wrong_value(prim, "end", end, f"a time at or after its start ({start:g} s)")
    return WordEdit(
        number=number,
        word_index=_integer(prim, "wordIndex"),
        old_text=_text(prim, "oldText"),
        new_text=_text(prim, "newText"),
        start=start,
        end=end,
        phones=_phone_arrays(prim),
        pronunciation=_text(prim, "pronunciation"),
    )


def read_word_edits(stage: Usd.Stage) -> tuple[WordEdit, ...]:
    """The active word edits on the composed track, in the order they were made (and apply)."""
    track = _track_prim(stage)
    prims = [prim for prim in track.GetChildren() if prim.GetTypeName() == schema.WORD_EDIT]
    return tuple(sorted((read_word_edit(prim) for prim in prims), key=lambda edit: edit.number))


def spliced(phones: Sequence[PhonemeSegment], start: float, end: float,
            replacement: Sequence[PhonemeSegment]) -> tuple[PhonemeSegment, ...]:
    """``phones`` with those inside ``start``..``end`` replaced by ``replacement``.

    A phone is inside when its middle is; one that reaches into the stretch
    from outside is cut at the stretch's edge.

    >>> old = [PhonemeSegment("AA", 0.0, 1.0), PhonemeSegment("B", 1.0, 2.0), PhonemeSegment("K", 2.0, 3.0)]
    >>> [(p.phoneme, p.start, p.end) for p in spliced(old, 0.9, 2.0, [PhonemeSegment("P", 0.9, 2.0)])]
    [('AA', 0.0, 0.9), ('P', 0.9, 2.0), ('K', 2.0, 3.0)]
    """
    before, after = [], []
    for phone in phones:
        middle = (phone.start + phone.end) / 2
        if middle < start:
            before.append(dataclasses.replace(phone, end=start) if phone.end > start else phone)
        elif middle >= end:
            after.append(dataclasses.replace(phone, start=end) if phone.start < end else phone)
    return (*before, *sorted(replacement, key=lambda p: p.start), *after)


def read_phones(stage: Usd.Stage) -> tuple[PhonemeSegment, ...]:
    """The composed phones of the line: the generated ones with every word edit's stretch replaced, in edit order.

    Empty for a shot made before phones were stored.
    """
    phones = _phone_arrays(_track_prim(stage))
    if not phones:
        return ()
    for edit in read_word_edits(stage):
        phones = spliced(phones, edit.start, edit.end, edit.phones)
    return phones
