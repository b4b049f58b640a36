"""Measuring a face asset's evaluated points: lip gap, lip-to-teeth distance, mouth width.

Face assets written by usdface store named vertices (``usdface:landmark:*``)
and vertex sets (``usdface:region:*``) on their meshes. :class:`FaceProbe`
reads them from a stage and measures any ``{mesh path: points}`` mapping,
such as :meth:`FaceEvaluator.evaluate`'s output (frames × n × 3) or
:meth:`FaceEvaluator.rest_points` (n × 3)::

    probe = FaceProbe.from_stage(stage)
    gaps = probe.lip_gap(evaluator.evaluate(weights))   # one value per frame
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from pxr import Sdf, Usd, UsdGeom

from ..errors import StageError
from ..visemes.names import LANDMARK_PREFIX, REGION_PREFIX
from .evaluator import find_skel_root


@dataclass(frozen=True)
class FaceProbe:
    """Where a face's landmarks and regions are: (mesh path, local point indices)."""

    landmarks: Mapping[str, tuple[str, int]]
    regions: Mapping[str, tuple[tuple[str, np.ndarray], ...]]

    @classmethod
    def from_stage(cls, stage: Usd.Stage, root: str | Sdf.Path | None = None) -> FaceProbe:
        """Read the landmark and region attributes of every mesh under the face's SkelRoot."""
        landmarks: dict[str, tuple[str, int]] = {}
        regions: dict[str, list[tuple[str, np.ndarray]]] = {}
        for prim in Usd.PrimRange(find_skel_root(stage, root)):
            if not prim.IsA(UsdGeom.Mesh):
                continue
            path = str(prim.GetPath())
            for attribute in prim.GetAttributes():
                name = attribute.GetName()
                if name.startswith(LANDMARK_PREFIX) and attribute.HasValue():
                    landmarks[name[len(LANDMARK_PREFIX):]] = (path, int(attribute.Get()))
                elif name.startswith(REGION_PREFIX) and attribute.HasValue():
                    regions.setdefault(name[len(REGION_PREFIX):], []).append((path, np.asarray(attribute.Get(), dtype=np.int64)))
        return cls(landmarks, {name: tuple(parts) for name, parts in regions.items()})

    def point(self, points: Mapping[str, np.ndarray], name: str) -> np.ndarray:
        """The landmark's position: (..., 3) for (..., n, 3) mesh points."""
        if name not in self.landmarks:
            raise StageError(f"the face has no landmark {name!r} (it has {', '.join(sorted(self.landmarks)) or 'none'})")
        path, index = self.landmarks[name]
        return np.asarray(_mesh_points(points, path))[..., index, :]

    def region_points(self, points: Mapping[str, np.ndarray], name: str) -> np.ndarray:
        """All points of a region: (..., k, 3)."""
        if name not in self.regions:
            raise StageError(f"the face has no region {name!r} (it has {', '.join(sorted(self.regions)) or 'none'})")
        return np.concatenate([np.asarray(_mesh_points(points, path))[..., indices, :] for path, indices in self.regions[name]], axis=-2)

    def lip_gap(self, points: Mapping[str, np.ndarray]) -> np.ndarray:
        """Vertical distance between the upper- and lower-lip centre vertices (upper minus lower, cm)."""
        return self.point(points, "upperLipCentre")[..., 1] - self.point(points, "lowerLipCentre")[..., 1]

    def mouth_width(self, points: Mapping[str, np.ndarray]) -> np.ndarray:
        """Distance between the mouth corners."""
        return np.linalg.norm(self.point(points, "mouthCornerLeft") - self.point(points, "mouthCornerRight"), axis=-1)

    def lower_lip_to_upper_teeth(self, points: Mapping[str, np.ndarray]) -> np.ndarray:
        """Distance from the lower-lip centre vertex to the nearest upper-teeth vertex."""
        lip = self.point(points, "lowerLipCentre")[..., None, :]
        return np.linalg.norm(self.region_points(points, "upperTeeth") - lip, axis=-1).min(axis=-1)


def _mesh_points(points: Mapping[str, np.ndarray], path: str) -> np.ndarray:
    if path not in points:
        raise StageError(f"no points given for mesh {path}")
    return points[path]
