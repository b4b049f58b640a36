"""Recognising the shape names a head file brings: ARKit shapes and the visemes of registered sets.

ARKit names are recognised in their common spellings: Apple's
(``mouthSmileLeft``), capitalised (``MouthSmileLeft``), snake case
(``mouth_smile_left``), ICT-FaceKit's ``_L``/``_R``, and behind any prefix a
separator ends (``blendShape1.jawOpen``, ``ARKit_jawOpen``, ``Head:jawOpen``):
leading words are dropped one at a time until a name is recognised. Viseme
names are those of every registered viseme set, behind the same prefixes
(Oculus's ``viseme_PP``, VRChat's ``vrc.v_pp``); a set counts only when
every viseme it speaks with is there, and the most detailed such set wins.

Recognised shapes get usdface's names (Apple's ARKit spelling, the set's
viseme names, and usdface's expression shapes ``blink``, ``browRaise`` and
``smileClosed``, which expression keys drive); others keep their own name,
made a valid identifier, and are kept but not driven by speech. ``overrides`` (``--names``) map a file's name
to an ARKit name, to ``SET:VISEME``, to another name, or to ``""`` (leave
the shape out).

>>> oculus = ["sil", "PP", "FF", "TH", "DD", "kk", "CH", "SS", "nn", "RR", "aa", "E", "ih", "oh", "ou"]
>>> found = recognise(["blendShape1.jawOpen", "Mouth_Smile_L", "tail", *(f"viseme_{v}" for v in oculus)])
>>> found.viseme_set, [(shape.source, shape.name, shape.kind) for shape in found.shapes[:4]]
('oculus15', [('blendShape1.jawOpen', 'jawOpen', 'arkit'), ('Mouth_Smile_L', 'mouthSmileLeft', 'arkit'), ('tail', 'tail', 'other'), ('viseme_PP', 'PP', 'viseme')])
>>> found.ignored[0][0]
'viseme_sil'
"""

from __future__ import annotations

import functools
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

from ..errors import FaceModelError
from ..visemes import sets
from ..visemes.names import EXPRESSION_SHAPES
from ..visemes.recipes import arkit_names

ARKIT, VISEME, EXPRESSION, OTHER = "arkit", "viseme", "expression", "other"
_WORD = re.compile(r"[A-Z]+(?![a-z])|[A-Z]?[a-z]+|[0-9]+")
_SEPARATORS = re.compile(r"[._:|/\- ]+")
_NOT_IDENTIFIER = re.compile(r"[^A-Za-z0-9_]")
_SIDES = {"l": "left", "left": "left", "r": "right", "right": "right"}


@dataclass(frozen=True)
class ShapeName:
    """A file's shape name, the channel name usdface gives it, and what it was recognised as."""

    source: str
    name: str
    kind: str  # arkit, viseme, expression (usdface's blink, browRaise, smileClosed) or other
    viseme_set: str | None = None


@dataclass(frozen=True)
class Recognition:
    """What :func:`recognise` made of a head's shape names."""

    shapes: tuple[ShapeName, ...]
    ignored: tuple[tuple[str, str], ...]  # (source name, why it was left out)
    viseme_set: str | None
    partial_sets: Mapping[str, tuple[str, ...]] = field(default_factory=dict)  # set -> visemes it lacks


def name_words(name: str) -> list[str]:
    """The lowercased words of a name (camel case and separators split it).

    >>> name_words("Wolf3D_EyeLeft")
    ['wolf', '3', 'd', 'eye', 'left']
    """
    return [word.lower() for word in _WORD.findall(name)]


def arkit_key(name: str) -> str:
    """A spelling-free key of a shape name: its words lowercased and joined, a side word last.

    >>> arkit_key("mouthSmile_L"), arkit_key("MouthSmileLeft"), arkit_key("mouth_smile_left"), arkit_key("JAW_OPEN")
    ('mouthsmileleft', 'mouthsmileleft', 'mouthsmileleft', 'jawopen')
    """
    words = name_words(name)
    side = ""
    if len(words) > 1 and words[-1] in _SIDES:
        side = _SIDES[words.pop()]
    return "".join(words) + side


@functools.cache
def _arkit_index() -> dict[str, str]:
    """{key: Apple's name} for the 52 shapes and the halves of those ARKit keeps whole."""
    index = {}
    for name in arkit_names():
        index[arkit_key(name)] = name
        if not name.endswith(("Left", "Right")):
            for side in ("Left", "Right"):
                index.setdefault(arkit_key(name + side), name + side)
    return index


def _tails(name: str) -> list[str]:
    """``name``, then ``name`` without its first word, and so on (words end at ``. _ : | / -`` or a space)."""
    tails = [name]
    for match in _SEPARATORS.finditer(name):
        tail = name[match.end():]
        if tail:
            tails.append(tail)
    return tails


def arkit_match(name: str) -> str | None:
    """Apple's spelling of the ARKit shape ``name`` names, or None.

    >>> arkit_match("ARKit_eyeBlink_L"), arkit_match("Head:JawOpen"), arkit_match("smile")
    ('eyeBlinkLeft', 'jawOpen', None)
    """
    index = _arkit_index()
    for tail in _tails(name):
        key = arkit_key(tail)
        if key in index:
            return index[key]
    return None


def _expression_match(name: str) -> str | None:
    """The usdface expression shape (blink, browRaise, smileClosed) ``name`` names, or None."""
    keys = {arkit_key(expression): expression for expression in EXPRESSION_SHAPES}
    return next((keys[arkit_key(tail)] for tail in _tails(name) if arkit_key(tail) in keys), None)


def _viseme_match(name: str, viseme_set: sets.VisemeSet) -> str | None:
    """The viseme of ``viseme_set`` that ``name`` names (case-insensitively where the set allows), or None."""
    folded = {viseme.lower(): viseme for viseme in viseme_set.visemes}
    case_free = len(folded) == len(viseme_set.visemes)
    for tail in _tails(name):
        if tail in viseme_set.visemes:
            return tail
        if case_free and tail.lower() in folded:
            return folded[tail.lower()]
    return None


def identifier(name: str) -> str:
    """``name`` as a valid USD prim name (other characters become ``_``).

    >>> identifier("Mouth Open.001"), identifier("3d")
    ('Mouth_Open_001', '_3d')
    """
    cleaned = _NOT_IDENTIFIER.sub("_", name.strip()) or "shape"
    return f"_{cleaned}" if cleaned[0].isdigit() else cleaned


def _override(source: str, target: str) -> ShapeName:
    """The shape ``--names`` makes of ``source``: ARKit, ``SET:VISEME`` or a plain name."""
    if ":" in target:
        set_name, viseme = target.split(":", 1)
        chosen = sets.viseme_set(set_name)
        chosen.check(viseme)
        if viseme == chosen.rest:
            raise FaceModelError(f"--names {source}={target}: the rest viseme has no shape; leave the shape out with {source}=")
        return ShapeName(source, viseme, VISEME, chosen.name)
    canonical = arkit_match(target)
    if canonical is not None and arkit_key(target) == arkit_key(canonical):
        return ShapeName(source, canonical, ARKIT)
    if identifier(target) != target:
        raise FaceModelError(f"--names {source}={target}: {target!r} is neither an ARKit name, SET:VISEME nor a valid name")
    return ShapeName(source, target, OTHER)


def recognise(names: Iterable[str], overrides: Mapping[str, str] | None = None) -> Recognition:
    """Recognise a head's shape names (each once, file order); see the module docstring."""
    names = list(dict.fromkeys(str(name) for name in names))
    overrides = dict(overrides or {})
    unknown = sorted(set(overrides) - set(names))
    if unknown:
        raise FaceModelError(f"--names names shapes the head does not have: {', '.join(unknown[:8])} (it has {', '.join(names[:12])})")
    ignored: list[tuple[str, str]] = []
    fixed: dict[str, ShapeName] = {}
    for source, target in overrides.items():
        if target == "":
            ignored.append((source, "left out by --names"))
        else:
            fixed[source] = _override(source, target)
    open_names = [name for name in names if name not in overrides]
    chosen, partial = _viseme_set(open_names, fixed)
    shapes: list[ShapeName] = []
    for source in names:
        if source in fixed:
            shapes.append(fixed[source])
        elif source in overrides:
            continue
        elif (canonical := arkit_match(source)) is not None:
            shapes.append(ShapeName(source, canonical, ARKIT))
        elif (expression := _expression_match(source)) is not None:
            shapes.append(ShapeName(source, expression, EXPRESSION))
        elif chosen is not None and (viseme := _viseme_match(source, chosen)) is not None:
            if viseme == chosen.rest:
                ignored.append((source, f"the {chosen.name} rest viseme: usdface's rest is every weight at 0"))
                continue
            shapes.append(ShapeName(source, viseme, VISEME, chosen.name))
        else:
            shapes.append(ShapeName(source, identifier(source), OTHER))
    kept, duplicates = _unique(shapes)
    ignored.extend(duplicates)
    return Recognition(tuple(kept), tuple(ignored), chosen.name if chosen is not None else None, partial)


def _viseme_set(names: Sequence[str], fixed: Mapping[str, ShapeName]) -> tuple[sets.VisemeSet | None, dict[str, tuple[str, ...]]]:
    """The most detailed registered set every speaking viseme of which the names hold, and the sets held in part."""
    complete: list[sets.VisemeSet] = []
    partial: dict[str, tuple[str, ...]] = {}
    candidates = [name for name in names if arkit_match(name) is None]
    for set_name in sets.viseme_sets():
        chosen = sets.viseme_set(set_name)
        speaking = [viseme for viseme in chosen.visemes if viseme != chosen.rest]
        found = {_viseme_match(name, chosen) for name in candidates}
        found |= {shape.name for shape in fixed.values() if shape.viseme_set == chosen.name}
        missing = tuple(viseme for viseme in speaking if viseme not in found)
        if not missing:
            complete.append(chosen)
        elif len(missing) <= len(speaking) // 2:
            partial[chosen.name] = missing
    if not complete:
        return None, partial
    return max(complete, key=lambda item: len(item.visemes)), partial


def _unique(shapes: list[ShapeName]) -> tuple[list[ShapeName], list[tuple[str, str]]]:
    """Shapes with distinct channel names: a second recognised one of a name is left out, a plain name renamed."""
    kept: list[ShapeName] = []
    ignored: list[tuple[str, str]] = []
    taken: dict[str, str] = {}
    for shape in sorted(shapes, key=lambda item: item.kind == OTHER):  # recognised names first
        if shape.name not in taken:
            taken[shape.name] = shape.source
            kept.append(shape)
        elif shape.kind != OTHER:
            ignored.append((shape.source, f"names the same shape as {taken[shape.name]} ({shape.name})"))
        else:
            number = 2
            while f"{shape.name}_{number}" in taken:
                number += 1
            renamed = ShapeName(shape.source, f"{shape.name}_{number}", OTHER)
            taken[renamed.name] = shape.source
            kept.append(renamed)
    order = {shape.source: position for position, shape in enumerate(shapes)}
    return sorted(kept, key=lambda item: order[item.source]), ignored
