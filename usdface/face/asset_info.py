"""What a face asset holds: parts, targets, vertex counts (``usdface face info``)."""

from __future__ import annotations

from pxr import Sdf, Usd, UsdGeom, UsdSkel

from .evaluator import FaceEvaluator, find_skel_root
from .landmarks import FaceProbe


def describe_face_asset(stage: Usd.Stage, root: str | Sdf.Path | None = None) -> dict:
    """A JSON-ready summary of the face under ``root`` (default: the stage's face SkelRoot)."""
    root_prim = find_skel_root(stage, root)
    evaluator = FaceEvaluator.from_stage(stage, root_prim.GetPath())
    targets: dict[str, list[str]] = {name: [] for name in evaluator.channels}
    meshes = []
    for mesh in evaluator.meshes:
        prim = stage.GetPrimAtPath(mesh.path)
        names = list(UsdSkel.BindingAPI(prim).GetBlendShapesAttr().Get() or []) if prim.HasAPI(UsdSkel.BindingAPI) else []
        for name in names:
            targets.setdefault(str(name), []).append(mesh.path)
        meshes.append({
            "path": mesh.path,
            "part": mesh.part,
            "points": int(mesh.rest_points.shape[0]),
            "faces": int(mesh.face_vertex_counts.size),
            "blend_shapes": len(names),
        })
    probe = FaceProbe.from_stage(stage, root_prim.GetPath())
    return {
        "root": str(root_prim.GetPath()),
        "up_axis": str(UsdGeom.GetStageUpAxis(stage)),
        "meters_per_unit": float(UsdGeom.GetStageMetersPerUnit(stage)),
        "points": sum(entry["points"] for entry in meshes),
        "faces": sum(entry["faces"] for entry in meshes),
        "meshes": meshes,
        "channels": list(evaluator.channels),
        "targets": {name: paths for name, paths in targets.items()},
        "layer_data": {str(key): value for key, value in dict(stage.GetRootLayer().customLayerData.get("usdface", {})).items()},
        "landmarks": sorted(probe.landmarks),
        "regions": sorted(probe.regions),
    }
