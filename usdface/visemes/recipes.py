"""fd16 visemes and expressions as weights of ARKit blend shapes (``data/arkit_recipes.toml``).

ARKit names come in two spellings: Apple's (``mouthSmileLeft``) and the
``_L``/``_R`` one ICT-FaceKit uses (``mouthSmile_L``). :func:`arkit_name`
turns either into Apple's; :func:`recipes_for_channels` resolves the
recipes onto a face's own channel names, whatever spelling it uses.

>>> arkit_name("mouthSmile_L"), arkit_name("mouthSmileLeft")
('mouthSmileLeft', 'mouthSmileLeft')
>>> recipes_for_channels(["jawOpen", "mouthStretch_L", "mouthStretch_R"])["N"]
{'jawOpen': 0.15, 'mouthStretch_L': 0.1, 'mouthStretch_R': 0.1}
"""

from __future__ import annotations

import functools
import logging
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from importlib import resources
from types import MappingProxyType

from ..errors import VisemeSetError
from .names import EXPRESSION_SHAPES, FD16_VISEMES

log = logging.getLogger(__name__)

_SIDES = {"_L": "Left", "_R": "Right", "_l": "Left", "_r": "Right"}


def arkit_name(name: str) -> str:
    """Apple's spelling of an ARKit shape name (``mouthSmile_L`` -> ``mouthSmileLeft``)."""
    name = str(name).strip()
    for suffix, side in _SIDES.items():
        if name.endswith(suffix):
            return name[: -len(suffix)] + side
    return name


@functools.cache
def _table() -> dict:
    return tomllib.loads((resources.files("usdface.visemes") / "data" / "arkit_recipes.toml").read_text(encoding="utf-8"))


@functools.cache
def arkit_names() -> tuple[str, ...]:
    """The 52 ARKit shape names (Apple's spelling)."""
    return tuple(_table()["arkit"]["names"])


def known_arkit_name(name: str) -> bool:
    """Whether ``name`` (either spelling) is an ARKit shape, or one half of a shape ARKit keeps whole."""
    canonical = arkit_name(name)
    names = set(arkit_names())
    for side in ("Left", "Right"):
        if canonical.endswith(side) and canonical[: -len(side)] in names:
            return True
    return canonical in names


def _recipes(section: str, expected: Sequence[str]) -> Mapping[str, Mapping[str, float]]:
    table = _table().get(section, {})
    if set(table) != set(expected):
        raise VisemeSetError(f"arkit_recipes.toml [{section}] must list exactly {', '.join(expected)}")
    recipes = {}
    for name in expected:
        weights = {}
        for key, value in table[name].items():
            if not known_arkit_name(key):
                raise VisemeSetError(f"arkit_recipes.toml: {name} uses {key!r}, which is not an ARKit shape")
            weights[arkit_name(key)] = float(value)
        recipes[name] = MappingProxyType(weights)
    return MappingProxyType(recipes)


@functools.cache
def viseme_recipes() -> Mapping[str, Mapping[str, float]]:
    """{fd16 viseme: {ARKit shape (Apple's spelling): weight}}."""
    return _recipes("visemes", FD16_VISEMES)


@functools.cache
def expression_recipes() -> Mapping[str, Mapping[str, float]]:
    """{expression shape (blink, browRaise, smileClosed): {ARKit shape: weight}}."""
    return _recipes("expressions", EXPRESSION_SHAPES)


def resolve_recipe(recipe: Mapping[str, float], channels: Iterable[str]) -> dict[str, float]:
    """A recipe's weights on a face's own channel names (shapes the face lacks are left out).

    A whole ARKit shape the face splits (``browInnerUp`` on a face with
    ``browInnerUp_L``/``_R``) drives both halves; a half the face keeps
    whole drives the whole shape with half the weight.
    """
    by_name = {arkit_name(channel): channel for channel in channels}
    weights: dict[str, float] = {}

    def add(channel: str, value: float) -> None:
        weights[channel] = weights.get(channel, 0.0) + value

    for key, value in recipe.items():
        canonical = arkit_name(key)
        halves = [half for side in ("Left", "Right") if (half := by_name.get(canonical + side))]
        if canonical in by_name:
            add(by_name[canonical], value)
        elif len(halves) == 2:
            for half in halves:
                add(half, value)
        elif canonical.endswith(("Left", "Right")) and canonical.removesuffix("Left").removesuffix("Right") in by_name:
            add(by_name[canonical.removesuffix("Left").removesuffix("Right")], 0.5 * value)
        else:
            log.debug("the face has no shape for %s", key)
    return weights


def recipes_for_channels(channels: Sequence[str], include_expressions: bool = True) -> dict[str, dict[str, float]]:
    """{viseme or expression: {channel: weight}} for a face with these channels."""
    recipes = dict(viseme_recipes())
    if include_expressions:
        recipes.update(expression_recipes())
    return {name: resolve_recipe(recipe, channels) for name, recipe in recipes.items()}
