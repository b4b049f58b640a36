"""Authoring blend-shape weight time samples: usdface vs a naive Usd.Attribute.Set loop vs the raw SetTimeSample floor."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from usdface.usd.timesamples import write_float_array_samples

from .harness import Row, best_time

SHAPES = 53
FPS = 60


def run(quick: bool) -> list[Row]:
    from pxr import Sdf, Usd, UsdSkel, Vt

    seconds = 60 if quick else 3600
    frames = seconds * FPS
    rng = np.random.default_rng(7)
    weights = rng.random((frames, SHAPES), dtype=np.float32)
    times = np.arange(frames, dtype=np.float64)
    path = Sdf.Path("/Anim.blendShapeWeights")

    def ours() -> None:
        layer = Sdf.Layer.CreateAnonymous(".usdc")
        write_float_array_samples(layer, path, times, weights)

    prebuilt = [Vt.FloatArray.FromNumpy(row) for row in weights]

    def floor() -> None:
        layer = Sdf.Layer.CreateAnonymous(".usdc")
        prim = Sdf.CreatePrimInLayer(layer, path.GetPrimPath())
        Sdf.AttributeSpec(prim, path.name, Sdf.ValueTypeNames.FloatArray)
        with Sdf.ChangeBlock():
            for time, value in zip(times.tolist(), prebuilt):
                layer.SetTimeSample(path, time, value)

    def naive() -> None:
        stage = Usd.Stage.CreateInMemory()
        anim = UsdSkel.Animation.Define(stage, "/Anim")
        attribute = anim.GetBlendShapeWeightsAttr()
        for time, row in zip(times.tolist(), weights):
            attribute.Set(Vt.FloatArray(row.tolist()), time)

    t_ours = best_time(ours, repeat=3)
    t_floor = best_time(floor, repeat=3)
    t_naive = best_time(naive, repeat=1)

    with tempfile.TemporaryDirectory() as tmp:
        layer = Sdf.Layer.CreateNew(str(Path(tmp) / "anim.usdc"))
        write_float_array_samples(layer, path, times, weights)
        t_save = best_time(layer.Save, repeat=1)
        size_mib = (Path(tmp) / "anim.usdc").stat().st_size / 2**20

    case = f"{seconds // 60} min @ {FPS} fps x {SHAPES} weights ({frames:,} samples)"
    return [
        Row(
            "timesamples",
            case,
            metrics={"ours_s": t_ours, "floor_s": t_floor, "naive_set_s": t_naive, "save_usdc_s": t_save, "usdc_MiB": size_mib},
            ratios={"ours/floor": t_ours / t_floor, "naive/ours": t_naive / t_ours},
            note="goal: ours <= 2 s for 1 h and <= 2x floor",
        )
    ]
