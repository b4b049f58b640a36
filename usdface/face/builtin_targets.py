"""The built-in head's targets: a small parametric mouth, lid and brow model.

Each target of ``data/builtin_targets.toml`` is a setting of a few
"muscles" (thesis ch. 4-6 in miniature): smooth displacement fields for
the mouth corners, lips, cheeks and tongue, applied to the rest points,
followed by a rotation of the jaw about its hinge weighted per vertex
(the lower lip, chin, lower teeth, tongue and mouth floor follow it). Blink
turns the upper lids (and lashes) about each eyeball's centre so they
slide over the eye; it carries an inbetween at half closure. Offsets are
the posed points minus the neutral (thesis eq. 7.1), kept sparse.
"""

from __future__ import annotations

import functools
import tomllib
from collections.abc import Mapping
from importlib import resources

import numpy as np

from ..errors import FaceModelError
from ..visemes.names import EXPRESSION_SHAPES, FD16_VISEMES
from .builtin_geometry import HeadGeometry, eye_coordinates, mouth_profile, smoothstep
from .model import FaceTarget
from .transfer import target_from_shapes

#: Offsets shorter than this (cm) are left out of the built-in targets.
TOLERANCE = 1e-4

SETTINGS = (
    "jaw", "corner_out", "corner_up", "corner_back", "protrude", "upper_lip", "lower_lip", "lower_lip_up",
    "lower_lip_back", "press", "cheek_up", "tongue_tip_up", "tongue_forward", "tongue_back_up", "tongue_down",
    "blink", "brow_up",
)


@functools.cache
def target_settings() -> dict[str, dict[str, float]]:
    """{target name: {setting: value}} for the 16 fd16 visemes and the expression shapes."""
    table = tomllib.loads((resources.files("usdface.face") / "data" / "builtin_targets.toml").read_text(encoding="utf-8"))
    visemes, expressions = table.get("visemes", {}), table.get("expressions", {})
    if set(visemes) != set(FD16_VISEMES) or set(expressions) != set(EXPRESSION_SHAPES):
        raise FaceModelError("builtin_targets.toml must define exactly the fd16 visemes and the expression shapes")
    settings = {}
    for name in (*FD16_VISEMES, *EXPRESSION_SHAPES):
        entry = {**visemes, **expressions}[name]
        unknown = set(entry) - set(SETTINGS)
        if unknown:
            raise FaceModelError(f"builtin_targets.toml: {name} has unknown settings {sorted(unknown)}")
        settings[name] = {key: float(entry.get(key, 0.0)) for key in SETTINGS}
    return settings


def pose(geometry: HeadGeometry, settings: Mapping[str, float], amount: float = 1.0) -> np.ndarray:
    """The (n, 3) points of the head posed by ``settings`` scaled by ``amount``."""
    value = {key: float(settings.get(key, 0.0)) * amount for key in SETTINGS}
    points = geometry.model.points
    posed = points + _mouth_fields(geometry, value) + _tongue_fields(geometry, value) + _brow_fields(geometry, value)
    posed = _rotate_jaw(geometry, posed, value["jaw"])
    if value["blink"]:
        posed = _close_lids(geometry, posed, value["blink"])
    return posed


def builtin_targets(geometry: HeadGeometry) -> tuple[FaceTarget, ...]:
    """All targets of the generic built-in head, fd16 visemes first."""
    neutral = geometry.model.points
    targets = []
    for name, settings in target_settings().items():
        inbetweens = {0.5: pose(geometry, settings, 0.5)} if settings["blink"] else None
        targets.append(target_from_shapes(name, neutral, pose(geometry, settings), inbetweens, tolerance=TOLERANCE))
    return tuple(targets)


def _mouth_fields(geometry: HeadGeometry, value: Mapping[str, float]) -> np.ndarray:
    spec, fields, points = geometry.spec, geometry.fields, geometry.model.points
    half_width = spec.mouth_half_width
    x = points[:, 0]
    u = x / half_width
    dv = fields["mouth_dv"]
    side = fields["side"]
    above = np.where(side != 0, side > 0, dv >= 0)
    region = fields["lip_region"]
    skin = fields["skin"]
    offsets = np.zeros_like(points)

    # mouth corners: sideways, up, back; zero at the centre, full at the corners, fading into the cheeks
    along = np.where(np.abs(u) <= 1.0, np.abs(u) ** 1.4, np.exp(-(((np.abs(u) - 1.0) * half_width / 1.5) ** 2)))
    height = np.exp(-((dv / np.where(above, 1.3, 1.5)) ** 2))
    corner = along * height * skin
    offsets[:, 0] += value["corner_out"] * np.sign(x) * corner
    offsets[:, 1] += value["corner_up"] * corner ** 1.3
    offsets[:, 2] -= value["corner_back"] * corner ** 1.3

    # both lips forward, strongest at the middle
    lips = mouth_profile(u, 0.5) * np.exp(-((dv / 1.05) ** 2)) * region
    offsets[:, 2] += value["protrude"] * lips

    # upper lip up, lower lip down / up-and-back (only on their own side of the slit)
    middle = mouth_profile(u, 0.7) * region
    upper = middle * above * np.exp(-((np.maximum(dv, 0.0) / 0.95) ** 2))
    lower = middle * ~above * np.exp(-((np.minimum(dv, 0.0) / 0.85) ** 2))
    offsets[:, 1] += value["upper_lip"] * upper
    offsets[:, 2] += 0.35 * value["upper_lip"] * upper
    offsets[:, 1] -= value["lower_lip"] * lower
    offsets[:, 2] += 0.3 * value["lower_lip"] * lower
    tuck = middle * ~above * np.exp(-((np.minimum(dv, 0.0) / 0.6) ** 2))
    offsets[:, 1] += value["lower_lip_up"] * tuck
    offsets[:, 2] -= value["lower_lip_back"] * tuck

    # pressed lips: the lip bulges flatten and squeeze toward the lip line
    bulge = mouth_profile(u, 0.5) * np.exp(-(((np.abs(dv) - 0.45) / 0.4) ** 2)) * region
    offsets[:, 2] -= 0.22 * value["press"] * bulge
    offsets[:, 1] -= 0.35 * value["press"] * dv * np.exp(-((dv / 0.8) ** 2)) * region

    # cheeks up and a little forward (smile)
    cheek = np.zeros(points.shape[0])
    for sign in (-1.0, 1.0):
        cheek += np.exp(-(((x - sign * 3.4) / 1.7) ** 2 + ((points[:, 1] + 1.2) / 1.8) ** 2))
    cheek *= skin * smoothstep(5.0, 8.0, points[:, 2])
    offsets[:, 1] += value["cheek_up"] * cheek
    offsets[:, 2] += 0.4 * value["cheek_up"] * cheek
    return _carry_into_socket(geometry, offsets)


def _carry_into_socket(geometry: HeadGeometry, offsets: np.ndarray) -> np.ndarray:
    """The mouth socket follows its rim (the lip edges), less and less toward its back."""
    depth, loop = geometry.fields["bag_depth"], geometry.fields["bag_loop"]
    inside = np.flatnonzero((depth > 0) & (loop >= 0))
    if inside.size == 0:
        return offsets
    start = geometry.model.part("MouthSocket").vertices[0]
    rim = start + loop[inside].astype(np.int64)
    offsets = offsets.copy()
    offsets[inside] = offsets[rim] * (1.0 - smoothstep(0.1, 1.0, depth[inside]))[:, None]
    return offsets


def _tongue_fields(geometry: HeadGeometry, value: Mapping[str, float]) -> np.ndarray:
    s = geometry.fields["tongue_s"]
    on = s >= 0
    s = np.clip(s, 0.0, 1.0)
    offsets = np.zeros_like(geometry.model.points)
    tip = smoothstep(0.45, 1.0, s) * on
    offsets[:, 1] += value["tongue_tip_up"] * 2.0 * tip * s
    offsets[:, 2] -= value["tongue_tip_up"] * 0.35 * tip
    front = smoothstep(0.5, 1.0, s) ** 1.5 * on
    offsets[:, 2] += value["tongue_forward"] * 0.8 * front
    offsets[:, 1] += value["tongue_forward"] * 1.4 * front
    offsets[:, 1] += value["tongue_back_up"] * 0.85 * np.exp(-(((s - 0.32) / 0.22) ** 2)) * on
    offsets[:, 1] -= value["tongue_down"] * 0.3 * on
    offsets[:, 2] -= value["tongue_down"] * 0.25 * on
    return offsets


def _brow_fields(geometry: HeadGeometry, value: Mapping[str, float]) -> np.ndarray:
    if not value["brow_up"]:
        return np.zeros_like(geometry.model.points)
    spec, points = geometry.spec, geometry.model.points
    above_eyes = points[:, 1] - spec.eye_centre[1]
    weight = smoothstep(0.75, 1.6, above_eyes) * smoothstep(9.0, 3.5, above_eyes)
    weight *= np.exp(-((points[:, 0] / 6.0) ** 4)) * smoothstep(3.0, 7.0, points[:, 2]) * geometry.fields["skin"]
    offsets = np.zeros_like(points)
    offsets[:, 1] = value["brow_up"] * weight
    return offsets


def _rotate_jaw(geometry: HeadGeometry, points: np.ndarray, degrees: float) -> np.ndarray:
    if not degrees:
        return points
    angle = np.radians(degrees) * geometry.fields["jaw"]
    hinge = geometry.spec.hinge
    y, z = points[:, 1] - hinge[1], points[:, 2] - hinge[2]
    cos, sin = np.cos(angle), np.sin(angle)
    rotated = points.copy()
    rotated[:, 1] = hinge[1] + y * cos - z * sin
    rotated[:, 2] = hinge[2] + y * sin + z * cos
    return rotated


def lid_angles(geometry: HeadGeometry, points: np.ndarray) -> np.ndarray:
    """Per vertex, the angle (radians, + closes) each lid vertex turns through at full blink."""
    spec, fields = geometry.spec, geometry.fields
    eye, dx, dy, _ = eye_coordinates(spec, points)
    u = np.clip(dx / spec.eye_half_width, -1.0, 1.0)
    upper_edge = spec.eye_upper * (1.0 - u * u) ** 0.7 - 0.06 * u
    lower_edge = -spec.eye_lower * (1.0 - u * u) ** 0.9 - 0.04 * u
    meet = lower_edge + 0.3 * (upper_edge - lower_edge)
    radius = np.sqrt(np.maximum((spec.eye_radius + 0.1) ** 2 - dx**2, 0.1))  # the lid's circle about the eye's X axis
    overlap = 0.12  # the lids close a little past the meeting line so no gap is left
    upper_turn = np.arctan2(upper_edge, radius) - np.arctan2(meet, radius) + overlap
    lower_turn = np.arctan2(meet, radius) - np.arctan2(lower_edge - 0.12, radius) + overlap
    centres = spec.eye_centres()[eye]
    lateral = np.abs(dx) / spec.eye_half_width
    near = smoothstep(1.6, 1.0, lateral) * smoothstep(centres[:, 2] - 1.0, centres[:, 2] + 0.2, points[:, 2])
    over = dy > meet
    upper_weight = np.exp(-np.maximum(dy - upper_edge - 0.25, 0.0) / 0.5)  # the lid margin turns fully
    lower_weight = np.exp(-np.maximum(lower_edge - 0.12 - dy, 0.0) / 0.35)
    angle = np.where(over, upper_turn * upper_weight, -lower_turn * lower_weight) * near
    lids = (fields["skin"] > 0) & (fields["bag_depth"] < 0)
    angle = np.where(lids, angle, 0.0)
    lashes = fields["lash"] > 0
    return np.where(lashes, upper_turn, angle)


def _close_lids(geometry: HeadGeometry, points: np.ndarray, amount: float) -> np.ndarray:
    """Turn the lids (and lashes) about each eyeball's horizontal axis by ``amount`` of a full blink."""
    angle = lid_angles(geometry, geometry.model.points) * amount
    eye = (geometry.model.points[:, 0] < 0).astype(np.int64)
    centres = geometry.spec.eye_centres()[eye]
    y, z = points[:, 1] - centres[:, 1], points[:, 2] - centres[:, 2]
    cos, sin = np.cos(angle), np.sin(angle)
    turned = points.copy()
    turned[:, 1] = centres[:, 1] + y * cos - z * sin
    turned[:, 2] = centres[:, 2] + y * sin + z * cos
    return turned
