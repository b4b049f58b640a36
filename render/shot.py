"""Reading a composed shot stage for rendering: timing, dialogue, visemes and the face's meshes.

Works with any stage holding a ``SkelRoot`` with blend shapes; the face is
evaluated by :class:`usdface.face.evaluator.FaceEvaluator` (frame ``f`` is
time code ``f``). Viseme markers are the ``UsdFaceVisemeMarker`` prims of
the composed stage: deactivated (deleted) and ``dropped`` markers are not
shown.
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pxr import Pcp, Usd, UsdGeom, UsdMedia, UsdShade

from usdface.errors import FaceModelError, StageError
from usdface.face.evaluator import FaceEvaluator, MeshData, find_skel_root
from usdface.face.model import triangulate
from usdface.schema import VISEME_MARKER
from usdface.usd.materials import bound_surface_look
from usdface.usd.track_prims import read_marker

from .geometry import HeadFrame, head_frame
from .movie import AudioClip
from .scene import PartMesh

log = logging.getLogger(__name__)

HIDDEN_REDUCTIONS = ("dropped",)


@dataclass(frozen=True)
class VisemeSpan:
    """A viseme shown from ``start`` to ``end`` seconds of the dialogue audio."""

    viseme: str
    start: float
    end: float


@dataclass(frozen=True)
class ShotInfo:
    """What the renderer needs to know about a shot besides its geometry."""

    path: Path
    fps: float
    time_codes_per_second: float
    first_frame: int
    last_frame: int
    up_axis: str
    face_root: str
    face_asset: str
    audio: AudioClip | None
    visemes: tuple[VisemeSpan, ...]

    def seconds(self, frame: float) -> float:
        """Stage time in seconds of time code ``frame``."""
        return frame / self.time_codes_per_second

    def visemes_at(self, frame: int) -> tuple[str, ...]:
        """The visemes active at ``frame`` (empty for silence), in marker order.

        Marker times count from the start of the dialogue file, so they follow
        the audio prim's ``startTime`` and ``mediaOffset``.
        """
        position = self.audio.offset_at(self.seconds(frame)) if self.audio else self.seconds(frame)
        active = [span.viseme for span in self.visemes if span.start <= position < span.end and span.viseme != "sil"]
        return tuple(dict.fromkeys(active))


def read_shot(stage: Usd.Stage, path: str | os.PathLike[str]) -> ShotInfo:
    """The timing, dialogue and viseme markers of a composed shot stage."""
    root = find_skel_root(stage)
    tcps = float(stage.GetTimeCodesPerSecond())
    fps = float(stage.GetFramesPerSecond()) or tcps
    if tcps <= 0:
        raise StageError(f"{path}: timeCodesPerSecond must be > 0")
    first, last = _frame_range(stage)
    return ShotInfo(
        path=Path(path),
        fps=fps,
        time_codes_per_second=tcps,
        first_frame=first,
        last_frame=last,
        up_axis=str(UsdGeom.GetStageUpAxis(stage)),
        face_root=str(root.GetPath()),
        face_asset=_face_asset(root, stage),
        audio=_dialogue(stage, tcps),
        visemes=_viseme_spans(stage),
    )


def _frame_range(stage: Usd.Stage) -> tuple[int, int]:
    if stage.HasAuthoredTimeCodeRange():
        start, end = stage.GetStartTimeCode(), stage.GetEndTimeCode()
    else:
        times = [
            t
            for prim in stage.Traverse()
            if prim.GetTypeName() == "SkelAnimation"
            for t in prim.GetAttribute("blendShapeWeights").GetTimeSamples()
        ]
        start, end = (min(times), max(times)) if times else (0.0, 0.0)
    first, last = int(math.ceil(start - 1e-6)), int(math.floor(end + 1e-6))
    if last < first:
        raise StageError(f"the stage's time range {start:g}-{end:g} holds no whole frame")
    return first, last


def _face_asset(root: Usd.Prim, stage: Usd.Stage) -> str:
    """The file the face comes from: the layer its first reference targets, else the stage's root layer."""
    for arc in Usd.PrimCompositionQuery(root).GetCompositionArcs():
        if arc.GetArcType() == Pcp.ArcTypeReference:
            layer = arc.GetTargetNode().layerStack.identifier.rootLayer
            return layer.realPath or layer.identifier
    return stage.GetRootLayer().realPath or stage.GetRootLayer().identifier


def _dialogue(stage: Usd.Stage, tcps: float) -> AudioClip | None:
    for prim in stage.Traverse():
        if not prim.IsA(UsdMedia.SpatialAudio):
            continue
        audio = UsdMedia.SpatialAudio(prim)
        asset = audio.GetFilePathAttr().Get()
        resolved = asset.resolvedPath if asset else ""
        if not resolved:
            continue
        start = audio.GetStartTimeAttr().Get()
        start_code = start.GetValue() if start is not None else 0.0
        offset = audio.GetMediaOffsetAttr().Get() or 0.0
        return AudioClip(Path(resolved), start=float(start_code) / tcps, media_offset=float(offset))
    return None


def _viseme_spans(stage: Usd.Stage) -> tuple[VisemeSpan, ...]:
    spans = []
    for prim in stage.Traverse():
        if prim.GetTypeName() != VISEME_MARKER:
            continue
        marker = read_marker(prim)  # a value of the wrong type is a StageError naming its layer
        if marker.reduction in HIDDEN_REDUCTIONS:
            continue
        spans.append(VisemeSpan(marker.viseme or "sil", marker.start, marker.start + marker.duration))
    return tuple(sorted(spans, key=lambda span: span.start))


class ShotFace:
    """The face of a shot: its meshes for the scene and their deformed points per frame."""

    def __init__(self, stage: Usd.Stage) -> None:
        # The evaluator reads animation through prims of ``stage``: keep the stage alive with it.
        self.stage = stage
        self.evaluator = FaceEvaluator.from_stage(stage)
        meshes = []
        for mesh in self.evaluator.meshes:
            prim = stage.GetPrimAtPath(mesh.path)
            color, opacity = material_look(prim)
            if opacity <= 0.0:
                log.info("%s is fully transparent (opacity 0); not rendered", mesh.path)
                continue
            meshes.append(part_mesh(mesh, color, opacity, vertex_opacity(prim, mesh.rest_points.shape[0])))
        if not meshes:
            raise FaceModelError(f"every mesh of {stage.GetRootLayer().identifier} is transparent")
        self.meshes = tuple(meshes)
        self._rendered = {mesh.name for mesh in self.meshes}

    def head(self, up_axis: str) -> HeadFrame:
        """The head's frame from the rest pose (so the framing never moves during a shot)."""
        parts: dict[str, list[np.ndarray]] = {}
        for mesh in self.meshes:
            parts.setdefault(mesh.part, []).append(mesh.rest_points)
        return head_frame(parts, up_axis)

    def points(self, frame: int) -> dict[str, np.ndarray]:
        """{mesh name: (n, 3) deformed points} at time code ``frame``."""
        evaluated = self.evaluator.evaluate(self.evaluator.animation_weights([frame]))
        return {name: points[0] for name, points in evaluated.items() if name in self._rendered}


def part_mesh(
    mesh: MeshData, base_color: tuple[float, float, float] | None = None, opacity: float = 1.0, vertex_alpha: np.ndarray | None = None
) -> PartMesh:
    """A renderable triangle mesh from the evaluator's mesh data."""
    counts, indices = mesh.face_vertex_counts, mesh.face_vertex_indices
    if counts.size == 0 or np.any(counts < 3) or int(counts.sum()) != indices.size:
        raise FaceModelError(f"{mesh.path}: faceVertexCounts do not match faceVertexIndices")
    triangles = triangulate(counts, indices).astype(np.uint32)
    return PartMesh(mesh.path, mesh.part, triangles, mesh.rest_points, base_color, opacity, vertex_alpha)


def vertex_opacity(prim: Usd.Prim, count: int) -> np.ndarray | None:
    """Per-vertex opacity where the bound UsdPreviewSurface reads it from a primvar (hair cards), else None."""
    material, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
    shader = material.ComputeSurfaceSource()[0] if material else None
    opacity = shader.GetInput("opacity") if shader else None
    if not opacity or not opacity.HasConnectedSource():
        return None
    source = opacity.GetConnectedSource()[0]
    reader = UsdShade.Shader(source.GetPrim())
    if not reader or reader.GetIdAttr().Get() != "UsdPrimvarReader_float":
        return None
    name = reader.GetInput("varname").Get() if reader.GetInput("varname") else None
    primvar = UsdGeom.PrimvarsAPI(prim).GetPrimvar(str(name)) if name else None
    if not primvar or primvar.GetInterpolation() not in (UsdGeom.Tokens.vertex, UsdGeom.Tokens.varying):
        return None
    values = np.asarray(primvar.ComputeFlattened(), dtype=np.float32)
    return values if values.shape == (count,) else None


def material_look(prim: Usd.Prim) -> tuple[tuple[float, float, float] | None, float]:
    """The constant ``diffuseColor`` (or None) and ``opacity`` of the UsdPreviewSurface bound to ``prim``."""
    look = bound_surface_look(prim)
    return (look.diffuse, look.opacity) if look is not None else (None, 1.0)
