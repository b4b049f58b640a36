"""Reference points from ``UsdSkel.BakeSkinning``, to check (and time against) :class:`FaceEvaluator`.

Bakes into a new anonymous layer that sublayers the asset: BakeSkinning
writes to the stage's edit target, and baking into a weaker layer than
the one holding the animation is silently lost.
"""

from __future__ import annotations

import os
import time

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel

from ..errors import StageError
from ..usd.timesamples import write_float_array_samples
from .evaluator import FaceEvaluator, find_skel_root


def bake_reference(asset: str | os.PathLike[str], weights: np.ndarray) -> tuple[dict[str, np.ndarray], float]:
    """World-space points baked by UsdSkel for one frame per row of ``weights``, and the bake's seconds.

    ``weights`` is (frames, channels) in the order of the asset's bound
    SkelAnimation blendShapes; frame f is authored at time code f.
    """
    layer = Sdf.Layer.CreateAnonymous("bake.usda")
    layer.subLayerPaths.append(str(asset))
    stage = Usd.Stage.Open(layer)
    root = find_skel_root(stage)
    evaluator = FaceEvaluator.from_stage(stage, root.GetPath())
    weights = np.asarray(weights, dtype=np.float32)
    if weights.ndim != 2 or weights.shape[1] != len(evaluator.channels):
        raise StageError(f"weights must be (frames, {len(evaluator.channels)}), got {weights.shape}")
    animation = _animation(stage, root)
    frames = weights.shape[0]
    write_float_array_samples(layer, animation.GetPath().AppendProperty("blendShapeWeights"), np.arange(frames), weights)
    started = time.perf_counter()
    if not UsdSkel.BakeSkinning(UsdSkel.Root(root), Gf.Interval(0, frames - 1)):
        raise StageError(f"UsdSkel.BakeSkinning failed on {asset}")
    seconds = time.perf_counter() - started
    xforms = UsdGeom.XformCache(Usd.TimeCode.Default())
    result = {}
    for mesh in evaluator.meshes:
        prim = stage.GetPrimAtPath(mesh.path)
        matrix = np.array(xforms.GetLocalToWorldTransform(prim), dtype=np.float64)
        attribute = UsdGeom.Mesh(prim).GetPointsAttr()
        local = np.stack([np.asarray(attribute.Get(frame), dtype=np.float64) for frame in range(frames)])
        result[mesh.path] = (local @ matrix[:3, :3] + matrix[3, :3]).astype(np.float32)
    return result, seconds


def _animation(stage: Usd.Stage, root: Usd.Prim) -> UsdSkel.Animation:
    for prim in Usd.PrimRange(root):
        if prim.IsA(UsdSkel.Skeleton):
            source = UsdSkel.BindingAPI(prim).GetInheritedAnimationSource()
            if source and source.IsA(UsdSkel.Animation):
                return UsdSkel.Animation(source)
    raise StageError(f"{root.GetPath()} has no Skeleton bound to a SkelAnimation")
