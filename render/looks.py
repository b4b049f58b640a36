"""Material looks: one Mitsuba BSDF per face part, kept as TOML data under ``looks/``.

A look file has one table per ``usdface:part`` token (``skin``, ``mouth``,
``teeth``, ``tongue``, ``eyes``, ``lashes``, ``other``); each names a
Mitsuba BSDF plugin and its parameters. Parts a look does not list use its
``other`` table. When a mesh's bound UsdPreviewSurface has a
``diffuseColor``, that colour replaces the look's base colour (so irises,
lips and brows keep the asset's colours) while the look gives the rest.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

from usdface.errors import RenderSettingsError

from .settings_files import read_settings, shipped

PARTS = ("skin", "mouth", "teeth", "tongue", "eyes", "lashes", "other")
BSDF_PLUGINS = ("principled", "diffuse", "plastic", "roughplastic", "conductor", "roughconductor", "dielectric")
DEFAULT_LOOK = "default"
#: The parameter that holds each plugin's base colour (replaced by a stage material's colour).
BASE_COLOR_PARAMETER = {"principled": "base_color", "diffuse": "reflectance", "plastic": "diffuse_reflectance", "roughplastic": "diffuse_reflectance"}


@dataclass(frozen=True)
class PartLook:
    """The material of one face part: a Mitsuba BSDF plugin and its parameters."""

    plugin: str
    parameters: tuple[tuple[str, float | tuple[float, float, float]], ...]
    two_sided: bool = False

    def bsdf_dict(self, base_color: tuple[float, float, float] | None = None) -> dict[str, Any]:
        """The BSDF as a ``mi.load_dict`` dictionary, its base colour replaced by ``base_color`` if given.

        >>> PartLook("diffuse", (("reflectance", (0.5, 0.4, 0.3)),)).bsdf_dict()
        {'type': 'diffuse', 'reflectance': {'type': 'rgb', 'value': [0.5, 0.4, 0.3]}}
        >>> PartLook("diffuse", ()).bsdf_dict(base_color=(0.1, 0.2, 0.3))["reflectance"]["value"]
        [0.1, 0.2, 0.3]
        """
        bsdf: dict[str, Any] = {"type": self.plugin}
        for name, value in self.parameters:
            bsdf[name] = {"type": "rgb", "value": list(value)} if isinstance(value, tuple) else value
        color_parameter = BASE_COLOR_PARAMETER.get(self.plugin)
        if base_color is not None and color_parameter is not None:
            bsdf[color_parameter] = {"type": "rgb", "value": [float(c) for c in base_color]}
        if self.two_sided:
            return {"type": "twosided", "material": bsdf}
        return bsdf


@dataclass(frozen=True)
class Look:
    """A named set of part materials."""

    name: str
    parts: tuple[tuple[str, PartLook], ...]

    def for_part(self, part: str) -> PartLook:
        """The material of ``part``, or of ``other`` when the look does not list it."""
        table = dict(self.parts)
        return table.get(part) or table["other"]


def available_looks() -> list[str]:
    """Names of the looks shipped with usdface."""
    return shipped("looks")


def load_look(name_or_path: str | os.PathLike[str] = DEFAULT_LOOK) -> Look:
    """A shipped look by name, or a look TOML file by path."""
    name, data = read_settings("looks", name_or_path, "look")
    return parse_look(name, data)


def parse_look(name: str, data: dict[str, Any]) -> Look:
    """Check a look's tables and turn them into a :class:`Look`."""
    unknown = sorted(set(data) - set(PARTS))
    if unknown:
        raise RenderSettingsError(f"look {name!r} has tables for unknown parts: {', '.join(unknown)} (parts: {', '.join(PARTS)})")
    if "other" not in data:
        raise RenderSettingsError(f"look {name!r} needs an [other] table for parts it does not list")
    parts = []
    for part, table in data.items():
        if not isinstance(table, dict):
            raise RenderSettingsError(f"look {name!r}: [{part}] must be a table")
        table = dict(table)
        plugin = table.pop("bsdf", None)
        if plugin not in BSDF_PLUGINS:
            raise RenderSettingsError(f"look {name!r}: [{part}] bsdf must be one of {', '.join(BSDF_PLUGINS)}; got {plugin!r}")
        two_sided = table.pop("two_sided", False)
        if not isinstance(two_sided, bool):
            raise RenderSettingsError(f"look {name!r}: [{part}] two_sided must be true or false")
        parameters = []
        for key, value in table.items():
            parameters.append((key, _parameter(name, part, key, value)))
        parts.append((part, PartLook(plugin, tuple(parameters), two_sided)))
    return Look(name, tuple(parts))


def _parameter(look: str, part: str, key: str, value: Any) -> float | tuple[float, float, float]:
    if isinstance(value, bool):
        raise RenderSettingsError(f"look {look!r}: [{part}] {key} must be a number or an RGB triple")
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, list) and len(value) == 3 and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        return (float(value[0]), float(value[1]), float(value[2]))
    raise RenderSettingsError(f"look {look!r}: [{part}] {key} must be a number or an RGB triple; got {value!r}")
