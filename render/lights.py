"""Lighting: head-relative light rigs kept as TOML under ``rigs/``, or the stage's UsdLux lights.

A rig places soft lights around the head by azimuth and elevation, each
as wide as a square of side ``size`` seen from ``distance`` (both in head
radii) and delivering its ``irradiance`` to the head, so one rig fits any
head size and stage units. Its environment is a constant colour or a
procedural sky-to-ground gradient. The rig is rendered as one
importance-sampled environment map. When the stage holds UsdLux lights
they replace the rig.
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
from pxr import Gf, Usd, UsdGeom, UsdLux

from usdface.errors import RenderSettingsError

from .geometry import HeadFrame
from .settings_files import read_settings, shipped

log = logging.getLogger(__name__)

DEFAULT_RIG = "studio"
Color = tuple[float, float, float]


@dataclass(frozen=True)
class AreaLight:
    """A soft light of the rig, aimed at the head's centre."""

    name: str
    azimuth: float
    elevation: float
    distance: float
    size: float
    irradiance: Color



@dataclass(frozen=True)
class Environment:
    """The light from everywhere else: ``constant`` (radiance) or ``gradient`` (zenith, horizon, ground)."""

    kind: str
    radiance: Color = (0.0, 0.0, 0.0)
    zenith: Color = (0.0, 0.0, 0.0)
    horizon: Color = (0.0, 0.0, 0.0)
    ground: Color = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class LightRig:
    """A named light rig."""

    name: str
    backdrop: Color
    environment: Environment
    lights: tuple[AreaLight, ...]


def available_rigs() -> list[str]:
    """Names of the rigs shipped with usdface."""
    return shipped("rigs")


def load_rig(name_or_path: str | os.PathLike[str] = DEFAULT_RIG) -> LightRig:
    """A shipped rig by name, or a rig TOML file by path."""
    _, data = read_settings("rigs", name_or_path, "light rig")
    return parse_rig(data)


def parse_rig(data: dict[str, Any]) -> LightRig:
    """Check a rig's content and turn it into a :class:`LightRig`."""
    name = str(data.get("name", "rig"))
    try:
        env = dict(data.get("environment", {"type": "constant", "radiance": [0, 0, 0]}))
        kind = env.pop("type", "constant")
        if kind == "constant":
            environment = Environment("constant", radiance=_color(env.get("radiance", [0, 0, 0])))
        elif kind == "gradient":
            environment = Environment(
                "gradient", zenith=_color(env["zenith"]), horizon=_color(env["horizon"]), ground=_color(env["ground"])
            )
        else:
            raise ValueError(f"environment type must be constant or gradient, not {kind!r}")
        lights = tuple(
            AreaLight(
                str(light["name"]),
                float(light["azimuth"]),
                float(light["elevation"]),
                _positive(light["distance"], "distance"),
                _positive(light["size"], "size"),
                _color(light["irradiance"]),
            )
            for light in data.get("lights", [])
        )
        backdrop = _color(data.get("backdrop", [0, 0, 0]))
    except (KeyError, TypeError, ValueError) as exc:
        raise RenderSettingsError(f"light rig {name!r} is malformed: {exc}") from exc
    names = [light.name for light in lights]
    if len(set(names)) != len(names):
        raise RenderSettingsError(f"light rig {name!r} repeats a light name: {', '.join(names)}")
    return LightRig(name, backdrop, environment, lights)


def _color(value: Any) -> Color:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = [value] * 3
    if not isinstance(value, list) or len(value) != 3:
        raise ValueError(f"a colour is a number or three numbers, not {value!r}")
    color = tuple(float(v) for v in value)
    if any(v < 0 or not math.isfinite(v) for v in color):
        raise ValueError(f"colour values must be finite and >= 0, not {value!r}")
    return color  # type: ignore[return-value]


def _positive(value: Any, what: str) -> float:
    number = float(value)
    if not number > 0:
        raise ValueError(f"{what} must be > 0, not {value!r}")
    return number


def gradient_map(environment: Environment, width: int = 64, height: int = 32) -> np.ndarray:
    """A latitude-longitude map (rows from zenith to nadir) blending zenith, horizon and ground.

    >>> env = Environment("gradient", zenith=(1, 1, 1), horizon=(0.5, 0.5, 0.5), ground=(0, 0, 0))
    >>> image = gradient_map(env, 8, 4)
    >>> image.shape, bool(image[0, 0, 0] > image[-1, 0, 0])
    ((4, 8, 3), True)
    """
    elevation = (0.5 - (np.arange(height) + 0.5) / height) * math.pi  # +pi/2 at the top row
    t = np.sin(elevation)[:, None]
    zenith, horizon, ground = (np.asarray(c, dtype=np.float32) for c in (environment.zenith, environment.horizon, environment.ground))
    sky = horizon + (zenith - horizon) * np.clip(t, 0, 1) ** 0.6
    below = horizon + (ground - horizon) * np.clip(-t, 0, 1) ** 0.4
    rows = np.where(t >= 0, sky, below).astype(np.float32)
    return np.ascontiguousarray(np.broadcast_to(rows[:, None, :], (height, width, 3)))


def rig_emitters(rig: LightRig, head: HeadFrame, mi: ModuleType) -> dict[str, dict[str, Any]]:
    """The rig as one Mitsuba environment emitter around ``head``.

    The rig's lights are baked into an importance-sampled environment map
    (:func:`rig_map`) rather than rendered as separate area emitters: with
    several emitters Mitsuba picks one per sample (more noise where a dim
    light is picked), and which one a given random number picks depends on
    the emitters' registry order in the process, so the same frame could
    get different noise in two scenes. One emitter keeps a frame's pixels a
    function of its seed alone.
    """
    entry: dict[str, Any] = {"type": "envmap", "bitmap": mi.Bitmap(rig_map(rig, head))}
    if head.up != (0.0, 1.0, 0.0):
        # Mitsuba's environment map is Y-up; turn it onto the stage's up axis.
        entry["to_world"] = mi.ScalarTransform4f().rotate(axis=[1, 0, 0], angle=90.0)
    return {"rig": entry}


#: Environment map size: 0.7 degrees per pixel, enough for soft lights a few degrees across.
MAP_WIDTH, MAP_HEIGHT = 512, 256


def map_directions(width: int = MAP_WIDTH, height: int = MAP_HEIGHT) -> tuple[np.ndarray, np.ndarray]:
    """Unit directions (h, w, 3) of a Y-up latitude-longitude map's pixel centres, and each pixel's solid angle (h, 1).

    Mitsuba's ``envmap`` maps a direction ``d`` to ``u = atan2(d.x, -d.z) / 2pi``
    and ``v = acos(d.y) / pi``.
    """
    theta = (np.arange(height) + 0.5) / height * math.pi
    phi = (np.arange(width) + 0.5) / width * 2.0 * math.pi
    t, p = np.meshgrid(theta, phi, indexing="ij")
    directions = np.stack([np.sin(t) * np.sin(p), np.cos(t), -np.sin(t) * np.cos(p)], axis=-1)
    solid_angle = (np.sin(theta) * (2.0 * math.pi / width) * (math.pi / height))[:, None]
    return directions, solid_angle


def rig_map(rig: LightRig, head: HeadFrame, width: int = MAP_WIDTH, height: int = MAP_HEIGHT) -> np.ndarray:
    """The rig as a linear-radiance latitude-longitude map (h, w, 3), rows from the up pole down.

    Each light is a soft-edged disc of angular radius ``atan(size / 2 /
    distance)`` around its direction, scaled so that a surface facing it
    receives exactly its ``irradiance``; the environment fills the rest.
    """
    directions, solid_angle = map_directions(width, height)
    up, front, right = np.asarray(head.up), np.asarray(head.front), head.right
    # Directions relative to the head: (right, up, front) -> the map's Y-up frame.
    local = directions[..., 0:1] * right + directions[..., 1:2] * up + directions[..., 2:3] * front
    image = np.empty((height, width, 3), dtype=np.float64)
    if rig.environment.kind == "constant":
        image[:] = rig.environment.radiance
    else:
        elevation_rows = gradient_map(rig.environment, 1, height)[:, 0, :]
        image[:] = elevation_rows[:, None, :]
    for light in rig.lights:
        axis = _light_axis(light)
        radius = math.atan(light.size / 2.0 / light.distance)
        cosine = np.einsum("hwc,c->hw", local, axis)
        angle = np.arccos(np.clip(cosine, -1.0, 1.0))
        # Full strength inside 80 % of the radius, fading to zero at the edge.
        weight = np.clip((radius - angle) / (0.2 * radius), 0.0, 1.0)
        received = float(np.sum(weight * np.maximum(cosine, 0.0) * solid_angle))
        if received <= 0:
            raise RenderSettingsError(f"light {light.name!r} is too small for the environment map; make it larger")
        image += weight[..., None] * (np.asarray(light.irradiance) / received)
    return np.ascontiguousarray(image, dtype=np.float32)


def _light_axis(light: AreaLight) -> np.ndarray:
    """A light's direction in the head's (right, up, front) frame."""
    azimuth, elevation = math.radians(light.azimuth), math.radians(light.elevation)
    return np.array([math.cos(elevation) * math.sin(azimuth), math.sin(elevation), math.cos(elevation) * math.cos(azimuth)])


def stage_emitters(stage: Usd.Stage, time: float, mi: ModuleType) -> dict[str, dict[str, Any]] | None:
    """The stage's UsdLux lights as Mitsuba scene entries, or None when it has none.

    Supported: RectLight, DiskLight, SphereLight (``treatAsPoint`` as a point
    light), DistantLight (its intensity taken as irradiance) and DomeLight
    (its texture as an environment map, else a constant colour). Emission is
    colour x intensity x 2^exposure, divided by the light's area when
    ``normalize`` is on. Shaping (spot cones, IES) is not rendered.
    """
    entries: dict[str, dict[str, Any]] = {}
    for index, prim in enumerate(p for p in stage.Traverse() if p.HasAPI(UsdLux.LightAPI)):
        entry = _usd_light(prim, time, mi)
        if entry is None:
            log.warning("light %s (%s) is not supported by the Mitsuba review render; skipped", prim.GetPath(), prim.GetTypeName())
            continue
        if prim.HasAPI(UsdLux.ShapingAPI):
            log.warning("light %s: shaping (cone, IES) is not rendered", prim.GetPath())
        entries[f"stage_light_{index}"] = entry
    return entries or None


def _usd_light(prim: Usd.Prim, time: float, mi: ModuleType) -> dict[str, Any] | None:
    light = UsdLux.LightAPI(prim)
    color = np.asarray(light.GetColorAttr().Get(time) or Gf.Vec3f(1, 1, 1), dtype=np.float64)
    intensity = float(light.GetIntensityAttr().Get(time) or 0.0) * 2.0 ** float(light.GetExposureAttr().Get(time) or 0.0)
    normalize = bool(light.GetNormalizeAttr().Get(time))
    matrix = UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(time)
    to_world = mi.ScalarTransform4f(np.array(matrix, dtype=np.float64).T.tolist())
    # UsdLux lights emit along their local -Z; Mitsuba's planar shapes emit along +Z.
    facing = mi.ScalarTransform4f().scale([-1.0, 1.0, -1.0])
    scale = _axis_scale(matrix)

    def radiance(area: float) -> dict[str, Any]:
        value = color * intensity / (area if normalize and area > 0 else 1.0)
        return {"type": "rgb", "value": value.tolist()}

    if prim.IsA(UsdLux.RectLight):
        rect = UsdLux.RectLight(prim)
        width, height = float(rect.GetWidthAttr().Get(time)), float(rect.GetHeightAttr().Get(time))
        area = width * height * scale[0] * scale[1]
        shape = to_world @ facing @ mi.ScalarTransform4f().scale([width / 2, height / 2, 1.0])
        return {"type": "rectangle", "to_world": shape, "emitter": {"type": "area", "radiance": radiance(area)}}
    if prim.IsA(UsdLux.DiskLight):
        r = float(UsdLux.DiskLight(prim).GetRadiusAttr().Get(time))
        area = math.pi * r * r * scale[0] * scale[1]
        shape = to_world @ facing @ mi.ScalarTransform4f().scale([r, r, 1.0])
        return {"type": "disk", "to_world": shape, "emitter": {"type": "area", "radiance": radiance(area)}}
    if prim.IsA(UsdLux.SphereLight):
        sphere = UsdLux.SphereLight(prim)
        r = float(sphere.GetRadiusAttr().Get(time)) * max(scale)
        center = list(matrix.ExtractTranslation())
        if sphere.GetTreatAsPointAttr().Get(time) or r <= 0:
            return {"type": "point", "position": center, "intensity": radiance(0.0)}
        area = 4.0 * math.pi * r * r
        return {"type": "sphere", "center": center, "radius": r, "emitter": {"type": "area", "radiance": radiance(area)}}
    if prim.IsA(UsdLux.DistantLight):
        direction = matrix.TransformDir(Gf.Vec3d(0, 0, -1)).GetNormalized()
        return {"type": "directional", "direction": list(direction), "irradiance": radiance(0.0)}
    if prim.IsA(UsdLux.DomeLight):
        asset = UsdLux.DomeLight(prim).GetTextureFileAttr().Get(time)
        texture = asset.resolvedPath if asset else ""
        if texture and Path(texture).is_file():
            return {"type": "envmap", "filename": texture, "scale": intensity, "to_world": to_world}
        return {"type": "constant", "radiance": radiance(0.0)}
    return None


def _axis_scale(matrix: Gf.Matrix4d) -> tuple[float, float, float]:
    rows = np.array(matrix, dtype=np.float64)[:3, :3]
    return tuple(float(v) for v in np.linalg.norm(rows, axis=1))  # type: ignore[return-value]
