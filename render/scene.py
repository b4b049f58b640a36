"""The Mitsuba scene of a face, built once and deformed per frame.

One Mitsuba mesh per face part, each with its part's material. A frame
moves the vertices through ``mi.traverse(scene)`` and ``params.update()``
(Mitsuba then rebuilds the BVH and recomputes smooth vertex normals), so
the scene is never reloaded and kernels compile only on the first frame.

Three passes render a frame: the beauty (``path`` integrator, RGBA), a
cheap AOV pass (albedo, shading normal, ray depth) and a 1-sample ID pass
whose shape indices map to part IDs (:data:`PART_IDS`).
"""

from __future__ import annotations

import logging
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import numpy as np

from usdface.errors import FaceModelError, RenderError, RenderSettingsError

from .camera import CameraView
from .looks import PARTS, Look

log = logging.getLogger(__name__)

#: The value of each part in the EXR ``ID`` channel; 0 is no surface.
PART_IDS: dict[str, int] = {part: index + 1 for index, part in enumerate(PARTS)}

_UNSAFE_ID = re.compile(r"[^A-Za-z0-9_]+")
#: The Mitsuba mesh attribute a hair card's per-vertex opacity is stored in.
VERTEX_OPACITY = "vertex_opacity"


@dataclass(frozen=True)
class PartMesh:
    """One triangle mesh of the face: its name (a USD path), part token, triangles, rest points and base colour."""

    name: str
    part: str
    triangles: np.ndarray  # (m, 3) uint32
    rest_points: np.ndarray  # (n, 3) float32
    base_color: tuple[float, float, float] | None = None  # from the asset's material; None: the look's
    opacity: float = 1.0  # below 1: the BSDF is wrapped in Mitsuba's mask (cut-out) adapter
    vertex_opacity: np.ndarray | None = None  # (n,) per-vertex opacity (hair cards): a mask read from a mesh attribute

    def __post_init__(self) -> None:
        points = np.asarray(self.rest_points)
        triangles = np.asarray(self.triangles)
        if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] == 0:
            raise FaceModelError(f"{self.name}: points must be (n, 3), got {points.shape}")
        if triangles.ndim != 2 or triangles.shape[1] != 3 or triangles.shape[0] == 0:
            raise FaceModelError(f"{self.name}: triangles must be (m, 3), got {triangles.shape}")
        if int(triangles.max()) >= points.shape[0]:
            raise FaceModelError(f"{self.name}: a triangle uses vertex {int(triangles.max())} of {points.shape[0]}")


@dataclass(frozen=True)
class FramePasses:
    """The images of one frame, each (height, width, channels) float32."""

    beauty: np.ndarray  # RGBA
    albedo: np.ndarray  # RGB
    normal: np.ndarray  # XYZ, world space
    depth: np.ndarray  # 1 channel, distance along the camera ray, 0 where no surface
    part_id: np.ndarray  # 1 channel, PART_IDS values


@dataclass(frozen=True)
class SceneSettings:
    """Film and integrator settings that fix the scene's kernels."""

    width: int
    height: int
    spp: int = 64
    aov_spp: int = 4
    max_depth: int = 8

    def __post_init__(self) -> None:
        if not (1 <= self.width <= 16384 and 1 <= self.height <= 16384):
            raise RenderSettingsError(f"resolution must be between 1x1 and 16384x16384, got {self.width}x{self.height}")
        if self.spp < 1 or self.aov_spp < 1:
            raise RenderSettingsError(f"samples per pixel must be >= 1, got spp={self.spp}, aov_spp={self.aov_spp}")
        if self.max_depth < 1:
            raise RenderSettingsError(f"max_depth must be >= 1, got {self.max_depth}")


def mitsuba_id(index: int, name: str) -> str:
    """A Mitsuba object id for mesh ``index`` named by a USD path.

    >>> mitsuba_id(2, "/Shot/Face/Head_Geo")
    'mesh2_Head_Geo'
    """
    leaf = _UNSAFE_ID.sub("_", name.rsplit("/", 1)[-1]).strip("_")
    return f"mesh{index}_{leaf}" if leaf else f"mesh{index}"


def scene_dict(
    mi: ModuleType,
    meshes: Sequence[PartMesh],
    look: Look,
    camera: CameraView,
    emitters: Mapping[str, dict[str, Any]],
    settings: SceneSettings,
    points: Mapping[str, np.ndarray] | None = None,
) -> dict[str, Any]:
    """The full ``mi.load_dict`` description of the face scene (meshes at ``points`` or at rest)."""
    description: dict[str, Any] = {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": settings.max_depth, "hide_emitters": True},
        "sensor": camera.sensor_dict(mi, settings.width, settings.height, settings.spp),
    }
    description.update(emitters)
    for index, mesh in enumerate(meshes):
        current = points.get(mesh.name, mesh.rest_points) if points is not None else mesh.rest_points
        description[mitsuba_id(index, mesh.name)] = _mitsuba_mesh(mi, mitsuba_id(index, mesh.name), mesh, current, look)
    return description


def _mitsuba_mesh(mi: ModuleType, identifier: str, mesh: PartMesh, points: np.ndarray, look: Look) -> Any:
    props = mi.Properties()
    bsdf = look.for_part(mesh.part).bsdf_dict(mesh.base_color)
    if mesh.vertex_opacity is not None:
        bsdf = {"type": "mask", "opacity": {"type": "mesh_attribute", "name": VERTEX_OPACITY}, "material": bsdf}
    elif mesh.opacity < 1.0:
        bsdf = {"type": "mask", "opacity": float(mesh.opacity), "material": bsdf}
    props["bsdf"] = mi.load_dict(bsdf)
    shape = mi.Mesh(
        identifier,
        vertex_count=int(mesh.rest_points.shape[0]),
        face_count=int(mesh.triangles.shape[0]),
        has_vertex_normals=True,
        has_vertex_texcoords=False,
        props=props,
    )
    if mesh.vertex_opacity is not None:
        shape.add_attribute(VERTEX_OPACITY, 1, np.clip(np.asarray(mesh.vertex_opacity, dtype=np.float32), 0.0, 1.0).tolist())
    params = mi.traverse(shape)
    params["vertex_positions"] = _float_buffer(params["vertex_positions"], points)
    params["faces"] = type(params["faces"])(np.ascontiguousarray(mesh.triangles, dtype=np.uint32).ravel())
    params.update()
    return shape


def _float_buffer(like: Any, points: np.ndarray) -> Any:
    """``points`` as the Dr.Jit array type Mitsuba stores vertex positions in."""
    return type(like)(np.ascontiguousarray(points, dtype=np.float32).ravel())


class FaceScene:
    """A face scene built once; :meth:`set_points` deforms it, :meth:`render` renders a frame."""

    def __init__(
        self,
        mi: ModuleType,
        meshes: Sequence[PartMesh],
        look: Look,
        camera: CameraView,
        emitters: Mapping[str, dict[str, Any]],
        settings: SceneSettings,
    ) -> None:
        if not meshes:
            raise FaceModelError("the face has no meshes to render")
        names = [mesh.name for mesh in meshes]
        if len(set(names)) != len(names):
            raise FaceModelError(f"mesh names repeat: {', '.join(names)}")
        self.mi = mi
        self.meshes = tuple(meshes)
        self.settings = settings
        self.camera = camera
        try:
            # Loading in parallel can order the emitters differently from run to run, which
            # changes which light each random sample picks: load serially so a frame's
            # pixels depend only on its seed.
            self.scene = mi.load_dict(scene_dict(mi, meshes, look, camera, emitters, settings), parallel=False)
        except RuntimeError as exc:
            raise RenderSettingsError(f"Mitsuba cannot build the scene: {exc}") from exc
        self.params = mi.traverse(self.scene)
        self._keys = {mesh.name: f"{mitsuba_id(i, mesh.name)}.vertex_positions" for i, mesh in enumerate(meshes)}
        self._current = {mesh.name: np.asarray(mesh.rest_points, dtype=np.float32) for mesh in meshes}
        self._aov_integrator = mi.load_dict({"type": "aov", "aovs": "albedo:albedo,normal:sh_normal,depth:depth"})
        self._id_integrator = mi.load_dict({"type": "aov", "aovs": "shape:shape_index"})
        self._id_lookup = self._shape_index_to_part_id()

    def _shape_index_to_part_id(self) -> np.ndarray:
        """Part ID for each value the ``shape_index`` AOV takes (0 where no surface).

        The JIT variants report a shape's Dr.Jit registry ID (unique in the
        process, so it depends on other live scenes); the scalar variants
        report its position in the scene plus one.
        """
        part_of = {mitsuba_id(i, mesh.name): PART_IDS.get(mesh.part, PART_IDS["other"]) for i, mesh in enumerate(self.meshes)}
        shapes = list(self.scene.shapes())
        if self.mi.variant().startswith("scalar"):
            values = [position + 1 for position in range(len(shapes))]
        else:
            import drjit as dr

            # drjit's stub says reinterpret_array returns object; it returns an instance of its first argument (a UInt32 array).
            values = [int(dr.reinterpret_array(self.mi.UInt32, self.mi.ShapePtr(shape))[0]) for shape in shapes]  # type: ignore[index]
        lookup = np.zeros(max(values, default=0) + 1, dtype=np.float32)
        for value, shape in zip(values, shapes):
            lookup[value] = part_of.get(shape.id(), 0)
        return lookup

    def set_points(self, points: Mapping[str, np.ndarray]) -> int:
        """Move the named meshes to ``points`` ({mesh name: (n, 3)}); returns how many changed.

        Meshes whose points equal the current ones are left alone; when none
        changed, the BVH is not rebuilt.
        """
        changed = 0
        for name, value in points.items():
            if name not in self._keys:
                raise FaceModelError(f"no mesh {name!r} in the scene (meshes: {', '.join(self._keys)})")
            value = np.asarray(value, dtype=np.float32)
            if value.shape != self._current[name].shape:
                raise FaceModelError(f"{name}: points are {value.shape}, the mesh has {self._current[name].shape}")
            if not np.all(np.isfinite(value)):
                raise FaceModelError(f"{name}: points hold NaN or infinite values")
            if np.array_equal(value, self._current[name]):
                continue
            key = self._keys[name]
            self.params[key] = _float_buffer(self.params[key], value)
            self._current[name] = value
            changed += 1
        if changed:
            self.params.update()
        return changed

    def render(self, seed: int) -> FramePasses:
        """Render the beauty, AOV and ID passes of the current pose with ``seed``."""
        mi = self.mi
        try:
            beauty = np.array(mi.render(self.scene, seed=seed, spp=self.settings.spp), dtype=np.float32)
            aovs = np.array(mi.render(self.scene, integrator=self._aov_integrator, seed=seed, spp=self.settings.aov_spp), dtype=np.float32)
            shape_index = np.array(mi.render(self.scene, integrator=self._id_integrator, seed=seed, spp=1), dtype=np.float32)
        except RuntimeError as exc:
            raise RenderError(f"Mitsuba failed to render: {exc}") from exc
        index = np.rint(shape_index[..., 0]).astype(np.int64)
        index[(index < 0) | (index >= self._id_lookup.size)] = 0
        return FramePasses(
            beauty=beauty,
            albedo=aovs[..., 0:3],
            normal=aovs[..., 3:6],
            depth=aovs[..., 6:7],
            part_id=self._id_lookup[index][..., None],
        )

    def render_beauty(self, seed: int) -> np.ndarray:
        """Only the beauty pass (RGBA), as Mitsuba renders it."""
        return np.array(self.mi.render(self.scene, seed=seed, spp=self.settings.spp), dtype=np.float32)
