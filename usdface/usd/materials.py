"""What a mesh's bound UsdPreviewSurface says about its look: colour, roughness, opacity."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

from pxr import Usd, UsdShade


@dataclass(frozen=True)
class SurfaceLook:
    """The constant inputs of a UsdPreviewSurface; None where the input is unset or connected to a texture."""

    diffuse: tuple[float, float, float] | None
    roughness: float | None
    opacity: float


def bound_surface_look(prim: Usd.Prim) -> SurfaceLook | None:
    """The look of the UsdPreviewSurface bound to ``prim``, or None when it has none.

    An ``opacity`` read from a primvar (a connected ``UsdPrimvarReader_float``)
    gives its reader's ``fallback``: the constant a consumer uses where it does
    not read the primvar per vertex.
    """
    material, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
    shader = material.ComputeSurfaceSource()[0] if material else None
    if not shader or shader.GetIdAttr().Get() != "UsdPreviewSurface":
        return None

    def constant(name: str) -> object:
        given = shader.GetInput(name)
        return given.Get() if given and not given.HasConnectedSource() else None

    opacity = shader.GetInput("opacity")
    if opacity and opacity.HasConnectedSource():
        fallback = UsdShade.Shader(opacity.GetConnectedSource()[0].GetPrim()).GetInput("fallback")
        alpha = fallback.Get() if fallback else None
    else:
        alpha = constant("opacity")
    # The schema's types: diffuseColor is a color3f (a Gf.Vec3f), roughness and opacity are floats.
    colour = cast("Sequence[float] | None", constant("diffuseColor"))
    roughness = cast("float | None", constant("roughness"))
    opacity_value = cast("float | None", alpha)
    return SurfaceLook(
        (float(colour[0]), float(colour[1]), float(colour[2])) if colour is not None else None,
        float(roughness) if roughness is not None else None,
        float(opacity_value) if opacity_value is not None else 1.0,
    )
