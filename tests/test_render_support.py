"""Synthetic faces and shot stages for the render tests, written with plain pxr calls.

The head is a UV-sphere ellipsoid (part ``skin``) whose lower front (the
"mouth region") moves with the ``AA`` and ``MBP`` blend shapes, with a
separately moving "jaw" (part ``teeth``) behind the lips. A shot follows
the usdface shot layout: ``shot.usda`` sublayers ``edits.usda``,
``anim.usdc`` and ``track.usda``, references ``face.usda`` under
``/Shot/Face`` and plays ``dialogue.wav`` through ``/Shot/Audio``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import soundfile
from pxr import Sdf, Usd, UsdGeom, UsdMedia, UsdSkel, Vt

from usdface.render.scene import PartMesh
from usdface.testing import assert_stage_valid

FPS = 24
HEAD_RADII = np.array([8.0, 11.0, 9.0])
# The "mouth region": lower front of the head.
MOUTH_BELOW = -0.25  # fraction of the height radius
FRONT_ABOVE = 0.55  # fraction of the depth radius


def uv_sphere(columns: int = 40, rows: int = 24, radii=(1.0, 1.0, 1.0), center=(0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points (n, 3) float32, faceVertexCounts and faceVertexIndices (quads, outward winding) of an ellipsoid."""
    theta = np.linspace(0.0, np.pi, rows + 1)
    phi = np.linspace(0.0, 2 * np.pi, columns, endpoint=False)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    unit = np.stack([np.sin(t) * np.cos(p), np.cos(t), np.sin(t) * np.sin(p)], axis=-1).reshape(-1, 3)
    points = (unit * np.asarray(radii) + np.asarray(center)).astype(np.float32)
    quads = []
    for i in range(rows):
        for j in range(columns):
            a, b = i * columns + j, i * columns + (j + 1) % columns
            c, d = (i + 1) * columns + j, (i + 1) * columns + (j + 1) % columns
            quads.append((a, b, d, c))
    indices = np.asarray(quads, dtype=np.int32).ravel()
    return points, np.full(len(quads), 4, dtype=np.int32), indices


def quads_to_triangles(indices: np.ndarray) -> np.ndarray:
    quads = indices.reshape(-1, 4)
    return np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]]).astype(np.uint32)


@dataclass(frozen=True)
class SyntheticFace:
    """The synthetic head: rest points, topology and the per-shape offsets of each mesh."""

    head_points: np.ndarray
    head_counts: np.ndarray
    head_indices: np.ndarray
    jaw_points: np.ndarray
    jaw_counts: np.ndarray
    jaw_indices: np.ndarray

    def mouth_region(self) -> np.ndarray:
        """Indices of head vertices in the mouth region."""
        p = self.head_points
        return np.flatnonzero((p[:, 1] < MOUTH_BELOW * HEAD_RADII[1]) & (p[:, 2] > FRONT_ABOVE * HEAD_RADII[2]))

    def offsets(self, shape: str) -> tuple[np.ndarray, np.ndarray]:
        """(head offsets of the mouth region, jaw offsets) of ``shape``: AA opens (moves down), MBP presses up."""
        region = self.mouth_region()
        drop = np.array([0.0, -2.5, -1.5]) if shape == "AA" else np.array([0.0, 0.8, 0.6])
        fall_off = np.clip((MOUTH_BELOW * HEAD_RADII[1] - self.head_points[region, 1]) / 2.0, 0.3, 1.0)[:, None]
        head = (drop * fall_off).astype(np.float32)
        jaw = np.tile(drop.astype(np.float32), (self.jaw_points.shape[0], 1))
        return head, jaw

    def part_meshes(self) -> list[PartMesh]:
        """The two meshes at rest, as the renderer takes them."""
        return [
            PartMesh("/Face/Head", "skin", quads_to_triangles(self.head_indices), self.head_points),
            PartMesh("/Face/Jaw", "teeth", quads_to_triangles(self.jaw_indices), self.jaw_points),
        ]


def synthetic_face() -> SyntheticFace:
    head = uv_sphere(40, 24, HEAD_RADII)
    jaw = uv_sphere(16, 8, (3.0, 1.0, 1.5), (0.0, -4.5, 6.0))
    return SyntheticFace(*head, *jaw)


def write_face_asset(path: Path, face: SyntheticFace) -> Path:
    """The synthetic face as a usdface-style face asset (SkelRoot, joint-less Skel, meshes with BlendShapes)."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    root = UsdSkel.Root.Define(stage, "/Face")
    Usd.ModelAPI(root).SetKind("component")
    stage.SetDefaultPrim(root.GetPrim())
    skeleton = UsdSkel.Skeleton.Define(stage, "/Face/Skel")
    region = face.mouth_region()
    for name, part, points, counts, indices in (
        ("Head", "skin", face.head_points, face.head_counts, face.head_indices),
        ("Jaw", "teeth", face.jaw_points, face.jaw_counts, face.jaw_indices),
    ):
        mesh = UsdGeom.Mesh.Define(stage, f"/Face/{name}")
        mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(points))
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(counts))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(indices))
        mesh.CreateExtentAttr(UsdGeom.PointBased.ComputeExtent(Vt.Vec3fArray.FromNumpy(points)))
        mesh.GetPrim().CreateAttribute("usdface:part", Sdf.ValueTypeNames.Token, custom=True, variability=Sdf.VariabilityUniform).Set(part)
        binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
        binding.CreateSkeletonRel().SetTargets([skeleton.GetPath()])
        targets = []
        for shape_name in ("AA", "MBP"):
            shape = UsdSkel.BlendShape.Define(stage, mesh.GetPath().AppendChild(shape_name))
            head_offsets, jaw_offsets = face.offsets(shape_name)
            if name == "Head":
                shape.CreateOffsetsAttr(Vt.Vec3fArray.FromNumpy(head_offsets))
                shape.CreatePointIndicesAttr(Vt.IntArray.FromNumpy(region.astype(np.int32)))
            else:
                shape.CreateOffsetsAttr(Vt.Vec3fArray.FromNumpy(jaw_offsets))
                shape.CreatePointIndicesAttr(Vt.IntArray.FromNumpy(np.arange(len(points), dtype=np.int32)))
            targets.append(shape.GetPath())
        binding.CreateBlendShapesAttr(["AA", "MBP"])
        binding.CreateBlendShapeTargetsRel().SetTargets(targets)
    stage.GetRootLayer().Save()
    return path


@dataclass(frozen=True)
class ShotPlan:
    """Which frames of the synthetic shot are closed (MBP) and open (AA)."""

    frames: int = 8
    closed: tuple[int, ...] = (0, 1, 2, 3)
    open: tuple[int, ...] = (4, 5, 6, 7)


def write_shot(folder: Path, plan: ShotPlan = ShotPlan(), face_asset: Path | None = None) -> Path:
    """A shot folder in the usdface layout around ``face_asset`` (default: the synthetic face); returns ``shot.usda``.

    The face's SkelRoot must be its default prim with a ``Skel`` child and
    ``AA`` and ``MBP`` blend shapes.
    """
    folder.mkdir(parents=True, exist_ok=True)
    if face_asset is None:
        face_asset = write_face_asset(folder / "face.usda", synthetic_face())
    seconds = plan.frames / FPS
    rate = 16000
    tone = 0.2 * np.sin(2 * np.pi * 220.0 * np.arange(int(rate * (seconds + 0.1))) / rate)
    soundfile.write(str(folder / "dialogue.wav"), tone.astype(np.float32), rate)

    edits = Sdf.Layer.CreateNew(str(folder / "edits.usda"))
    edits.Save()

    anim_layer = Sdf.Layer.CreateNew(str(folder / "anim.usdc"))
    anim_stage = Usd.Stage.Open(anim_layer)
    anim = UsdSkel.Animation.Define(anim_stage, "/Shot/Face/Anim")
    anim.CreateBlendShapesAttr(["AA", "MBP"])
    weights = anim.CreateBlendShapeWeightsAttr()
    for frame in range(plan.frames):
        weights.Set(Vt.FloatArray([1.0 if frame in plan.open else 0.0, 1.0 if frame in plan.closed else 0.0]), frame)
    anim_layer.Save()

    track_layer = Sdf.Layer.CreateNew(str(folder / "track.usda"))
    track_stage = Usd.Stage.Open(track_layer)
    track = track_stage.DefinePrim("/Shot/VisemeTrack", "UsdFaceVisemeTrack")
    track.GetAttribute("visemeSet").Set("fd16")
    track.GetAttribute("duration").Set(seconds)
    for name, viseme, frames in (("m0_MBP", "MBP", plan.closed), ("m1_AA", "AA", plan.open)):
        marker = track_stage.DefinePrim(f"/Shot/VisemeTrack/{name}", "UsdFaceVisemeMarker")
        marker.GetAttribute("viseme").Set(viseme)
        marker.GetAttribute("start").Set(frames[0] / FPS)
        marker.GetAttribute("duration").Set(len(frames) / FPS)
        marker.GetAttribute("reduction").Set("kept")
    dropped = track_stage.DefinePrim("/Shot/VisemeTrack/m2_N", "UsdFaceVisemeMarker")
    dropped.GetAttribute("viseme").Set("N")
    dropped.GetAttribute("start").Set(0.0)
    dropped.GetAttribute("duration").Set(seconds)
    dropped.GetAttribute("reduction").Set("dropped")
    track_layer.Save()

    shot_layer = Sdf.Layer.CreateNew(str(folder / "shot.usda"))
    shot_layer.subLayerPaths = ["./edits.usda", "./anim.usdc", "./track.usda"]
    shot_layer.timeCodesPerSecond = FPS
    shot_layer.framesPerSecond = FPS
    shot_layer.startTimeCode = 0
    shot_layer.endTimeCode = plan.frames - 1
    stage = Usd.Stage.Open(shot_layer)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    shot = UsdGeom.Xform.Define(stage, "/Shot")
    stage.SetDefaultPrim(shot.GetPrim())
    face_prim = stage.DefinePrim("/Shot/Face")
    face_prim.GetReferences().AddReference(f"./{os.path.relpath(face_asset, folder)}")
    skeleton = stage.OverridePrim("/Shot/Face/Skel")
    UsdSkel.BindingAPI.Apply(skeleton).CreateAnimationSourceRel().SetTargets([Sdf.Path("/Shot/Face/Anim")])
    audio = UsdMedia.SpatialAudio.Define(stage, "/Shot/Audio")
    audio.CreateFilePathAttr(Sdf.AssetPath("./dialogue.wav"))
    audio.CreateAuralModeAttr(UsdMedia.Tokens.nonSpatial)
    audio.CreateStartTimeAttr(Sdf.TimeCode(0))
    shot_layer.Save()
    return folder / "shot.usda"


def test_synthetic_shot_is_a_valid_stage(tmp_path):
    shot = write_shot(tmp_path / "shot")
    stage = assert_stage_valid(shot)
    assert stage.GetPrimAtPath("/Shot/Face").IsA(UsdSkel.Root)
    assert assert_stage_valid(tmp_path / "shot" / "face.usda").GetDefaultPrim().GetName() == "Face"


def test_synthetic_face_moves_only_the_mouth_region():
    face = synthetic_face()
    region = face.mouth_region()
    assert 0 < region.size < face.head_points.shape[0] // 4
    head, jaw = face.offsets("AA")
    assert head.shape == (region.size, 3) and np.all(head[:, 1] < 0) and np.all(jaw[:, 1] < 0)
