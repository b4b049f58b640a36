"""Fast authoring of array-valued time samples (blend-shape weights).

``Usd.Attribute.Set`` per frame pays for change notification on every call;
writing through ``Sdf.Layer.SetTimeSample`` inside one ``Sdf.ChangeBlock``
with rows converted by ``Vt.FloatArray.FromNumpy`` is several times faster
(see ``benchmarks/bench_timesamples.py``). Store such layers as usdc.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pxr import Sdf, Vt

from ..errors import StageError


def ensure_attribute_spec(
    layer: Sdf.Layer,
    attribute_path: Sdf.Path,
    type_name: Sdf.ValueTypeName = Sdf.ValueTypeNames.FloatArray,
    variability: Sdf.Variability = Sdf.VariabilityVarying,
) -> Sdf.AttributeSpec:
    """The attribute spec at ``attribute_path`` in ``layer``, created (with ``over`` parents) if missing."""
    spec = layer.GetAttributeAtPath(attribute_path)
    if spec:
        if spec.typeName != type_name:
            raise StageError(f"{attribute_path} is {spec.typeName} in {layer.identifier}, expected {type_name}")
        return spec
    prim_spec = Sdf.CreatePrimInLayer(layer, attribute_path.GetPrimPath())
    return Sdf.AttributeSpec(prim_spec, attribute_path.name, type_name, variability)


def write_float_array_samples(
    layer: Sdf.Layer,
    attribute_path: Sdf.Path | str,
    times: Sequence[float] | np.ndarray,
    values: np.ndarray,
    clear_existing: bool = True,
) -> int:
    """Author one ``float[]`` time sample per row of ``values`` at ``times``.

    ``values`` is (frames x elements). Existing samples of the attribute in
    ``layer`` are cleared first unless ``clear_existing`` is False. Returns
    the number of samples written.
    """
    attribute_path = Sdf.Path(str(attribute_path))
    values = np.ascontiguousarray(values, dtype=np.float32)
    times = np.asarray(times, dtype=np.float64)
    if values.ndim != 2 or values.shape[0] != times.shape[0]:
        raise ValueError(f"values must be (frames x elements) with one row per time; got {values.shape} for {times.shape[0]} times")
    with Sdf.ChangeBlock():
        spec = ensure_attribute_spec(layer, attribute_path)
        if clear_existing:
            spec.ClearInfo("timeSamples")
        for time, row in zip(times.tolist(), values):
            layer.SetTimeSample(attribute_path, time, Vt.FloatArray.FromNumpy(row))
    return int(times.shape[0])
