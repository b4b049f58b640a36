"""Reading the baked blend-shape weights of a SkelAnimation (a shot's ``/Shot/Face/Anim``).

:func:`read_baked_weights` is the one reader of ``blendShapeWeights``: it
refuses, with :class:`~usdface.errors.StageError`, a missing animation, an
animation without time samples, a sample whose weight count differs from
``blendShapes`` and weights that are not finite.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pxr import Usd, UsdSkel

from ..errors import StageError
from .shot import ANIM_PRIM


@dataclass(frozen=True, eq=False)
class BakedWeights:
    """``weights[f, c]``: the weight of channel ``channels[c]`` at time code ``time_codes[f]``."""

    channels: tuple[str, ...]
    time_codes: np.ndarray  # (frames,) float64
    time_codes_per_second: float
    weights: np.ndarray  # (frames, channels) float32

    @property
    def seconds(self) -> np.ndarray:
        """The time of each frame in seconds."""
        return self.time_codes / self.time_codes_per_second


def read_baked_weights(source: Usd.Stage | Usd.Prim, times: Sequence[float] | None = None) -> BakedWeights:
    """The weights of a SkelAnimation prim, or of a shot stage's ``/Shot/Face/Anim``.

    ``times``: the time codes to read at (USD interpolates between samples;
    a time at which the attribute has no value reads as zeros, the rest
    face). Default: every authored sample, of which there must be one.
    """
    if isinstance(source, Usd.Stage):
        stage, path = source, ANIM_PRIM
    else:
        stage, path = source.GetStage(), source.GetPath()
    where = stage.GetRootLayer().identifier
    prim = stage.GetPrimAtPath(path)
    if not prim or not prim.IsA(UsdSkel.Animation):
        raise StageError(f"{where} has no baked weights (no SkelAnimation at {path}); run 'usdface bake' first")
    animation = UsdSkel.Animation(prim)
    attribute = animation.GetBlendShapeWeightsAttr()
    channels = tuple(str(name) for name in animation.GetBlendShapesAttr().Get() or ())
    if times is None:
        time_codes = np.asarray(attribute.GetTimeSamples(), dtype=np.float64)
        if time_codes.size == 0:
            raise StageError(f"{where} has no baked weights ({attribute.GetPath()} has no time samples); run 'usdface bake' first")
    else:
        time_codes = np.asarray([float(time) for time in times], dtype=np.float64)
    weights = np.zeros((time_codes.size, len(channels)), dtype=np.float32)
    for row, time in enumerate(time_codes.tolist()):
        values = attribute.Get(time)
        if values is None:
            continue
        values = np.asarray(values, dtype=np.float32)
        if values.shape != (len(channels),):
            raise StageError(f"{attribute.GetPath()} has {values.size} weights at time {time:g} but {len(channels)} blendShapes")
        weights[row] = values
    finite = np.isfinite(weights).all(axis=1)
    if not finite.all():
        time = time_codes[int(np.argmin(finite))]
        raise StageError(f"{attribute.GetPath()} has weights that are not finite (NaN or infinity) at time {time:g}")
    return BakedWeights(channels, time_codes, float(stage.GetTimeCodesPerSecond()), weights)
