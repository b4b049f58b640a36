"""The built-in face: a generic procedural head and specific variants of it.

``builtin_face(0)`` is the generic model (its targets shaped directly);
``builtin_face(n)`` for n >= 1 is a specific head: the generic neutral
reshaped by a smooth warp (``data/builtin_variants.toml``) with the generic
targets transferred onto it by the thesis's eq. 7.3 (same offsets, scaled
by M). All variants share one topology, so landmarks and regions carry over.
The generic model is kept in the user cache folder, keyed by the code and
data it is generated from, so it is built once per installation.

The thesis: Tunde Adegbola, *Facial Animation and Speech Synthesis*, MS thesis, DigiPen Institute of Technology, 2008.
"""

from __future__ import annotations

import functools
import tomllib
from collections.abc import Mapping
from importlib import resources
from typing import TYPE_CHECKING

import numpy as np

from ..cache import load_entry, store_entry
from ..errors import FaceModelError
from .builtin_key import model_cache_key
from .model import FaceModel
from .storage import model_from_arrays, model_to_arrays
from .transfer import specialise

if TYPE_CHECKING:
    from .builtin_geometry import HeadSpec

@functools.cache
def builtin_variants() -> tuple[Mapping[str, float | str], ...]:
    """The variant table: entry 0 is the generic head."""
    table = tomllib.loads((resources.files("usdface.face") / "data" / "builtin_variants.toml").read_text(encoding="utf-8"))
    return tuple(table["variants"])


@functools.cache
def generic_builtin_face(use_cache: bool = True) -> FaceModel:
    """The generic built-in head with all its targets (from the user cache when current)."""
    key = model_cache_key()
    if use_cache:
        cached = load_entry(key)
        if cached is not None:
            return model_from_arrays(cached)
    from .builtin_geometry import head_geometry
    from .builtin_targets import builtin_targets

    geometry = head_geometry()
    face = geometry.model.with_changes(targets=builtin_targets(geometry))
    if use_cache:
        store_entry(key, model_to_arrays(face))
    return face


def builtin_face(variant: int = 0, modifier: float = 1.0) -> FaceModel:
    """The built-in face: 0 is the generic head, 1.. are specific heads (eq. 7.3 with M = ``modifier``).

    The variants are listed by :func:`builtin_variants`:

    >>> [entry["name"] for entry in builtin_variants()]
    ['generic', 'broad', 'long']
    """
    variants = builtin_variants()
    if not isinstance(variant, (int, np.integer)) or not 0 <= variant < len(variants):
        raise FaceModelError(f"built-in face variant must be 0..{len(variants) - 1}, got {variant!r}")
    generic = generic_builtin_face()
    entry = variants[variant]
    if variant == 0 and modifier == 1.0:
        return generic
    if variant == 0:
        points = generic.points
    else:
        from .builtin_geometry import head_spec

        points = warp_head(head_spec(), generic, entry)
    name = "usdface_builtin_generic" if variant == 0 else f"usdface_builtin_{entry['name']}"
    face = specialise(generic, points, modifier=modifier, name=name)
    return face.with_changes(metadata={**face.metadata, "variant": str(variant), "variantName": str(entry["name"])})


def warp_head(spec: HeadSpec, generic: FaceModel, entry: Mapping[str, float | str]) -> np.ndarray:
    """The generic neutral reshaped by one variant entry; eyeballs move rigidly with their centres."""
    from .builtin_geometry import smoothstep

    points = generic.points

    def setting(key: str, default: float) -> float:
        return float(entry.get(key, default))

    def warp(p: np.ndarray) -> np.ndarray:
        centre = spec.centre
        q = (p - centre) * np.array([setting("width", 1.0), setting("height", 1.0), setting("depth", 1.0)]) + centre
        lower = smoothstep(spec.mouth_y + 1.5, spec.mouth_y - 2.5, p[:, 1])
        q[:, 0] += setting("jaw_width", 0.0) * p[:, 0] * lower
        chin = smoothstep(spec.mouth_y - 2.0, spec.mouth_y - 4.0, p[:, 1]) * smoothstep(4.0, 8.0, p[:, 2])
        q[:, 2] += setting("chin", 0.0) * chin
        q[:, 1] -= 0.5 * setting("chin", 0.0) * chin
        nose = np.exp(-((p[:, 0] / 1.6) ** 2 + ((p[:, 1] - 1.0) / 2.0) ** 2)) * smoothstep(9.5, 12.0, p[:, 2])
        q[:, 2] += setting("nose", 0.0) * nose
        top = smoothstep(spec.eye_centre[1] + 1.5, spec.eye_centre[1] + 4.0, p[:, 1])
        q += (setting("cranium", 1.0) - 1.0) * (p - centre) * top[:, None]
        lips = np.exp(-((p[:, 0] / 2.2) ** 2 + ((p[:, 1] - spec.mouth_y) / 1.0) ** 2)) * smoothstep(9.0, 10.5, p[:, 2])
        q[:, 2] += setting("lips", 0.0) * lips
        eyes = np.exp(-(((np.abs(p[:, 0]) - abs(spec.eye_centre[0])) / 1.8) ** 2 + ((p[:, 1] - spec.eye_centre[1]) / 1.6) ** 2))
        q[:, 0] += setting("eyes", 0.0) * np.sign(p[:, 0]) * eyes
        return q

    warped = warp(points)
    for part in generic.parts:
        if part.kind != "eyes":
            continue
        for number, centre in enumerate(spec.eye_centres()):
            mine = part.vertices[(points[part.vertices, 0] < 0) == bool(number)]
            warped[mine] = points[mine] + warp(centre[None])[0] - centre
    return warped
