"""Bring your own head: a face model's targets adapted onto a head mesh of any topology.

The thesis's eq. 7.3 needs the specific head to share the generic model's
topology. :func:`adapt` removes that limit:

1. **Alignment.** Named landmarks on the head (:data:`LANDMARK_NAMES`,
   read by :func:`read_landmarks`) and the same names on the source give
   a similarity (Umeyama); the head is turned and moved into the source's
   frame (Y up, facing +Z, centimetres) and keeps its own size: the
   source is scaled to it instead.
2. **Registration.** The source's skin, decimated to about
   :data:`COARSE_VERTICES` vertices, is registered onto the head surface by
   optimal-step non-rigid ICP with landmark terms
   (:func:`usdface.face.registration.nicp`); every source vertex then takes
   the affine transform blended at its closest point on that coarse skin.
3. **Transfer.** Each head vertex gets its closest point (triangle and
   barycentric coordinates) on the registered source skin. A target's
   offsets there are the source offsets interpolated barycentrically and
   turned by the local rotation of the registration there (displacements
   carried in local frames): the rotation nearest (polar decomposition) to
   the linear part of the affine transforms blended at that point. The
   stiffness keeps that field smooth, so it follows how the head is turned
   and bent locally without the noise of single triangles. The articulation modifier M of eq. 7.3 is
   applied when the model is written (:func:`write_face_asset`'s
   ``modifier``), as for every face asset.
4. **Inner parts.** The source's mouth socket, teeth, tongue, eyes and
   lashes, and the skin parts a head does not replace (the ICT-FaceKit eye
   sockets: :attr:`SourceFace.surface_parts`), come along, moved by the blended affine transforms, their
   offsets turned by its rotation.
5. **Closure.** The lip-closing shapes (MBP, smileClosed, or the MBP recipe
   on an ARKit face) and the blinks are measured on the head and corrected
   so the lips and lids meet (:mod:`usdface.face.closure`). The inner-lip
   line is the head's shortest path from mouth corner to mouth corner
   through the lip centres carried from the source; the lid rims are the
   head's own eye holes (the two arcs of the border through the eye
   corners), or, where the source's eye holes are no lid rims (ICT-FaceKit's
   skin ends inside the socket) or the head's eyes are filled, the source's
   rims (:attr:`SourceFace.rims`) carried onto the head. A head with filled
   eyes and a source without rims (the built-in) keeps its transferred
   blinks. What was measured and corrected (gap before and after, mm) is
   kept in the metadata ``adaptClosure``.

The head must have an open mouth (a lip slit: the upper and lower lip
separate surfaces) for the mouth to open; a head whose lips are one
closed surface gets the transferred offsets all the same, so its lips
stretch instead of parting. A head whose mouth is filled (triangles join
its inner-lip contours) still has its lips closed on MBP: the filling
stretches shut with them.

The thesis: Tunde Adegbola, *Facial Animation and Speech Synthesis*, MS thesis, DigiPen Institute of Technology, 2008.
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, TypeAlias

import numpy as np

from ..errors import FaceModelError, InputFileError
from .mesh_io import HeadMesh, read_mesh
from .model import FaceModel, FacePart, FaceTarget, Inbetween, vertex_normals
from .photofit_landmarks import EYELIDS, LANDMARK_NAMES, MULTI_PIE
from .topology import border_edges, edge_neighbours, face_corners, faces_submesh, triangulate, unique_edges
from .transfer import DEFAULT_TOLERANCE

if TYPE_CHECKING:
    import scipy.sparse as sp

    from .closure import ClosureReport
    from .registration import TriangleSurface

# SciPy (through .registration) is imported where it is used, so ``import usdface.face`` stays quick.

log = logging.getLogger(__name__)

#: Lid rims as Multi-PIE numbers, inner to outer corner: (upper, lower) per eye.
ICT_RIMS: Mapping[str, tuple[tuple[int, ...], tuple[int, ...]]] = MappingProxyType({
    "Right": ((39, 38, 37, 36), (39, 40, 41, 36)),
    "Left": ((42, 43, 44, 45), (42, 47, 46, 45)),
})

#: The command line's ``--landmarks`` value that has them found on renders of the head
#: (:func:`usdface.render.landmarks.auto_landmarks`, given to :func:`adapt` as its finder).
AUTO = "auto"
#: The registration's source skin is decimated to about this many vertices.
COARSE_VERTICES = 3000
#: Registered source skin counts as on the head when nearer to it than this share of the head size, off its open borders.
ON_HEAD_DISTANCE = 0.02
#: Below this share of the source skin on the head, the registration has failed.
MIN_ON_HEAD = 0.3


@dataclass(frozen=True, eq=False)
class SourceFace:
    """A face model to adapt from, its landmark vertices (names of :data:`LANDMARK_NAMES` and others)
    and the parts a head's surface replaces (default: every part of kind ``skin``)."""

    model: FaceModel
    landmarks: Mapping[str, int]
    surface_parts: tuple[str, ...] = ()
    #: Lid rims, carried onto heads whose own eye holes cannot serve (filled eyes, or a source whose eye holes
    #: are socket borders): ``{"Left" | "Right": (upper rim, lower rim)}``, source vertices inner to outer corner.
    rims: Mapping[str, tuple[tuple[int, ...], tuple[int, ...]]] = field(default_factory=dict)

    def replaced_parts(self) -> list[FacePart]:
        """The parts the head replaces."""
        if self.surface_parts:
            return [self.model.part(name) for name in self.surface_parts]
        return [part for part in self.model.parts if part.kind == "skin"]


def ict_source(directory: str | os.PathLike[str]) -> SourceFace:
    """The ICT-FaceKit generic model with its 53 ARKit shapes; landmarks from its Multi-PIE 68 vertices."""
    from .ict import import_ict, load_ict_arrays

    model = import_ict(directory)
    multi_pie = load_ict_arrays(directory)["multi_pie_68"]
    landmarks = {name: int(multi_pie[number]) for name, number in {**MULTI_PIE, **EYELIDS}.items()}
    landmarks.update({f"multiPie{number:02d}": int(vertex) for number, vertex in enumerate(multi_pie)})
    rims = {side: (_vertices(multi_pie, upper), _vertices(multi_pie, lower)) for side, (upper, lower) in ICT_RIMS.items()}
    # The eye sockets stay: a head's eye holes need them.
    return SourceFace(model, landmarks, ("Skin",), rims)


def _vertices(multi_pie: np.ndarray, numbers: tuple[int, ...]) -> tuple[int, ...]:
    """The ICT-FaceKit vertices of these Multi-PIE numbers."""
    return tuple(int(multi_pie[number]) for number in numbers)


def builtin_source() -> SourceFace:
    """The generic built-in head (16 visemes, blink, browRaise, smileClosed) with landmarks found on its skin."""
    from .builtin import builtin_face
    from .builtin_geometry import head_spec

    model = builtin_face(0)
    spec = head_spec()
    skin = np.concatenate([part.vertices for part in model.parts if part.kind == "skin"])
    points = model.points[skin]
    front = points[:, 2] > spec.centre[2]

    def nearest(goal: np.ndarray, mask: np.ndarray) -> int:
        candidates = np.flatnonzero(mask & front)
        return int(skin[candidates[np.argmin(np.linalg.norm(points[candidates] - goal, axis=1))]])

    def foremost(mask: np.ndarray) -> int:
        candidates = np.flatnonzero(mask & front)
        return int(skin[candidates[np.argmax(points[candidates, 2])]])

    midline = np.abs(points[:, 0]) < 0.15
    mouth_y = spec.mouth_y
    eye = spec.eye_centre
    landmarks = {
        "upperLipTop": foremost(midline & (points[:, 1] > mouth_y + 0.2) & (points[:, 1] < mouth_y + 1.0)),
        "lowerLipBottom": foremost(midline & (points[:, 1] < mouth_y - 0.2) & (points[:, 1] > mouth_y - 1.0)),
        "noseTip": foremost(midline & (points[:, 1] > mouth_y + 1.0) & (points[:, 1] < eye[1])),
        "chin": foremost(midline & (points[:, 1] < mouth_y - 2.5) & (points[:, 1] > mouth_y - 5.0)),
        "mouthCornerLeft": model.landmark("mouthCornerLeft"),
        "mouthCornerRight": model.landmark("mouthCornerRight"),
    }
    nose = points[np.flatnonzero(skin == landmarks["noseTip"])[0]]
    lip = points[np.flatnonzero(skin == landmarks["upperLipTop"])[0]]
    landmarks["subnasale"] = nearest(np.array([0.0, 0.35 * nose[1] + 0.65 * lip[1], lip[2]]), midline & (points[:, 1] > lip[1]) & (points[:, 1] < nose[1]))
    for side, sign in (("Left", 1.0), ("Right", -1.0)):
        centre = eye * np.array([sign, 1.0, 1.0])
        lateral = np.array([sign * spec.eye_half_width, 0.0, 0.0])
        near = np.linalg.norm(points - centre, axis=1) < spec.eye_radius + 1.5
        landmarks[f"eyeOuterCorner{side}"] = nearest(centre + lateral, near)
        landmarks[f"eyeInnerCorner{side}"] = nearest(centre - lateral, near)
    return SourceFace(model, landmarks)


def read_landmarks(path: str | os.PathLike[str]) -> dict[str, int | np.ndarray]:
    """Landmarks from a JSON file: ``{"landmarks": {name: vertex id | [x, y, z]}}`` (or the inner object alone).

    Names are those of :data:`LANDMARK_NAMES` (``multiPieNN`` names are
    accepted too when adapting from ICT-FaceKit); a vertex id counts from
    0 in the head file's vertex order, a position is in the file's units.
    """
    path = Path(path)
    try:
        table = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputFileError(f"cannot read landmarks file {path}: {exc.strerror}") from exc
    except ValueError as exc:
        raise InputFileError(f"{path} is not JSON: {exc}") from exc
    if isinstance(table, dict) and isinstance(table.get("landmarks"), dict):
        table = table["landmarks"]
    if not isinstance(table, dict) or not table:
        raise InputFileError(f"{path}: expected an object of landmark names")
    result: dict[str, int | np.ndarray] = {}
    for name, value in table.items():
        if isinstance(value, bool):
            raise InputFileError(f"{path}: landmark {name} must be a vertex id or [x, y, z], got {value!r}")
        if isinstance(value, int):
            result[str(name)] = value
        elif isinstance(value, list) and len(value) == 3 and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            result[str(name)] = np.asarray(value, dtype=np.float64)
        else:
            raise InputFileError(f"{path}: landmark {name} must be a vertex id or [x, y, z], got {value!r}")
    return result


def _source(source: str | SourceFace, ict_dir: str | os.PathLike[str] | None) -> SourceFace:
    if isinstance(source, SourceFace):
        return source
    if source == "builtin":
        return builtin_source()
    if source == "ict":
        if ict_dir is None:
            raise FaceModelError("adapting from ICT-FaceKit needs its FaceXModel folder (ict_dir)")
        return ict_source(ict_dir)
    raise FaceModelError(f"source must be 'builtin', 'ict' or a SourceFace, got {source!r}")


def _units(head: HeadMesh, cm_per_unit: float | None) -> float:
    """Centimetres per unit of the head file: given, stated by the file, or guessed from the head's size."""
    if cm_per_unit is not None:
        if not np.isfinite(cm_per_unit) or cm_per_unit <= 0:
            raise FaceModelError(f"units must be a positive number of centimetres per unit, got {cm_per_unit}")
        return float(cm_per_unit)
    if head.cm_per_unit is not None:
        return head.cm_per_unit
    size = float(np.linalg.norm(np.ptp(head.points, axis=0)))
    for scale in (1.0, 0.1, 100.0, 2.54):  # cm, mm, m, inches: a head is 15-80 cm across its bounding box
        if 15.0 <= size * scale <= 80.0:
            return scale
    raise FaceModelError(f"cannot tell the head's units from its size ({size:g} units across): give the centimetres per unit")


def skin_mesh(model: FaceModel, parts: list[FacePart]) -> tuple[np.ndarray, np.ndarray]:
    """(vertices, triangles over those vertices) of ``parts`` of ``model``."""
    faces = np.concatenate([model.part_faces(part) for part in parts])
    return faces_submesh(model.face_vertex_counts, model.face_vertex_indices, faces)


def _coarse(points: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The skin decimated to about :data:`COARSE_VERTICES` vertices (as it is when already small)."""
    if points.shape[0] <= COARSE_VERTICES:
        return points, triangles
    import fast_simplification

    coarse_points, coarse_triangles = fast_simplification.simplify(
        points.astype(np.float32), triangles.astype(np.int32), target_reduction=1.0 - COARSE_VERTICES / points.shape[0]
    )
    return np.asarray(coarse_points, dtype=np.float64), np.asarray(coarse_triangles, dtype=np.int64)


def _barycentric_matrix(surface: TriangleSurface, query: np.ndarray) -> sp.csr_matrix:
    """(q, surface vertices) weights of each query point's closest surface point."""
    import scipy.sparse as sp

    closest = surface.closest(query)
    rows = np.repeat(np.arange(query.shape[0]), 3)
    columns = surface.triangles[closest.triangle].reshape(-1)
    return sp.csr_matrix((closest.barycentric.reshape(-1), (rows, columns)), shape=(query.shape[0], surface.points.shape[0]))


def _apply(affines: np.ndarray, points: np.ndarray) -> np.ndarray:
    return np.einsum("ni,nij->nj", np.c_[points, np.ones(points.shape[0])], affines)


def _rotations(linear: np.ndarray) -> np.ndarray:
    """The nearest rotations (polar decomposition) of (n, 3, 3) row-vector linear maps."""
    u, _, vt = np.linalg.svd(linear)
    flip = np.linalg.det(u @ vt) < 0
    u[flip, :, -1] *= -1
    return u @ vt


#: A landmark finder: ``finder(points, triangles)`` of the head mesh -> {landmark name: position in the head's units}.
LandmarkFinder: TypeAlias = Callable[[np.ndarray, np.ndarray], Mapping[str, np.ndarray]]


@dataclass(frozen=True, eq=False)
class _Head:
    """The head in the source's frame (Y up, facing +Z, the source's units divided by ``scale``)."""

    mesh: HeadMesh
    #: Centimetres per unit of the head file.
    cm: float
    #: The head's size over the source's: the source's points divided by it lie on the head.
    scale: float
    points: np.ndarray
    triangles: np.ndarray
    surface: TriangleSurface
    #: The given landmarks the source has too, in the source's frame.
    given: Mapping[str, np.ndarray]


@dataclass(frozen=True, eq=False)
class _Skin:
    """The source's replaced parts (its skin) registered onto the head."""

    parts: tuple[FacePart, ...]
    #: Source vertices of the skin, and per source vertex its position among them (-1 off the skin).
    vertices: np.ndarray
    position: np.ndarray
    #: The skin at the head's scale, its triangles over skin positions, and one 4×3 affine per skin vertex.
    rest: np.ndarray
    triangles: np.ndarray
    affines: np.ndarray
    #: The decimated skin the registration ran on, and its affines.
    coarse: TriangleSurface
    coarse_affines: np.ndarray


@dataclass(frozen=True, eq=False)
class _Fit:
    """The registered source and where each head vertex lies on its skin."""

    face: SourceFace
    head: _Head
    skin: _Skin
    #: Per head vertex, the skin positions of its closest skin triangle, the barycentric coordinates there and the local rotation.
    corners: np.ndarray
    barycentric: np.ndarray
    rotations: np.ndarray
    matcher: _GeodesicMatcher

    @property
    def model(self) -> FaceModel:
        """The source's face model."""
        return self.face.model


def adapt(
    mesh: str | os.PathLike[str] | HeadMesh,
    source: str | SourceFace = "builtin",
    landmarks: Mapping[str, int | np.ndarray] | str | os.PathLike[str] | LandmarkFinder | None = None,
    ict_dir: str | os.PathLike[str] | None = None,
    units: float | None = None,
    name: str | None = None,
    overlap: str = "source",
) -> FaceModel:
    """The source's targets adapted onto ``mesh`` (a head of any topology; see the module docstring).

    ``mesh``: a file (:func:`usdface.face.mesh_io.read_mesh`) or a
    :class:`HeadMesh`. ``source``: ``"builtin"``, ``"ict"`` (with
    ``ict_dir``, the FaceXModel folder) or a :class:`SourceFace`.
    ``landmarks``: a JSON file or mapping (:func:`read_landmarks`), at least
    5 names the source has too, or a :data:`LandmarkFinder` called on the
    head mesh (such as :func:`usdface.render.landmarks.auto_landmarks`,
    which finds them on renders). ``units``: centimetres per unit of the
    head file when the file does not say (default: guessed from its size).
    ``overlap``: how far closed lips may press past each other after the
    closure correction (:func:`usdface.face.closure.close`): ``"source"``, as
    far as the source's shape does on its own head, or ``"none"``.
    """
    from .closure import OVERLAP_POLICIES

    if overlap not in OVERLAP_POLICIES:
        raise FaceModelError(f"overlap must be one of {', '.join(OVERLAP_POLICIES)}, got {overlap!r}")
    mesh = mesh if isinstance(mesh, HeadMesh) else read_mesh(mesh)
    face = _source(source, ict_dir)
    triangles = triangulate(mesh.face_vertex_counts, mesh.face_vertex_indices)
    head = _align(mesh, triangles, face, _head_landmarks(mesh, triangles, landmarks), units)
    fit = _correspond(face, head, _register(face, head))
    model = _assemble(fit, name or f"{mesh.name}_adapted")
    targets, closure = _close(fit, model, overlap)
    if not closure.shapes:
        return model.with_changes(targets=targets)
    log.info("adapt: closure %s", closure.summary())
    return model.with_changes(targets=targets, metadata={**model.metadata, "adaptClosure": closure.summary()})


def _head_landmarks(
    mesh: HeadMesh, triangles: np.ndarray, landmarks: Mapping[str, int | np.ndarray] | str | os.PathLike[str] | LandmarkFinder | None
) -> Mapping[str, int | np.ndarray]:
    """The head's landmarks: given, read from a file (:func:`read_landmarks`) or found by a :data:`LandmarkFinder`."""
    if landmarks is None:
        raise FaceModelError(f"adapting a head needs landmarks: a JSON file naming some of {', '.join(LANDMARK_NAMES)}")
    if isinstance(landmarks, str) and landmarks == AUTO:
        raise FaceModelError("landmarks='auto' is found on renders: pass usdface.render.landmarks.auto_landmarks as landmarks")
    if isinstance(landmarks, Mapping):
        return landmarks
    if callable(landmarks):
        return dict(landmarks(mesh.points, triangles))
    return read_landmarks(landmarks)


def _align(mesh: HeadMesh, triangles: np.ndarray, face: SourceFace, landmarks: Mapping[str, int | np.ndarray], units: float | None) -> _Head:
    """The head turned and moved into the source's frame by the landmarks they share (step 1)."""
    from .registration import TriangleSurface, umeyama

    model = face.model
    common = [key for key in landmarks if key in face.landmarks]
    if len(common) < 5:
        raise FaceModelError(
            f"only {len(common)} of the given landmarks ({', '.join(landmarks) or 'none'}) are known; "
            f"give at least 5 of {', '.join(LANDMARK_NAMES)}"
        )
    cm = _units(mesh, units)
    goal = np.stack([_landmark_point(mesh, key, landmarks[key]) for key in common]) * cm
    scale, rotation, translation = umeyama(goal, model.points[[face.landmarks[key] for key in common]])
    points = (mesh.points * cm) @ rotation.T + translation / scale
    goal = goal @ rotation.T + translation / scale
    return _Head(mesh, cm, scale, points, triangles, TriangleSurface(points, triangles), dict(zip(common, goal)))


def _register(face: SourceFace, head: _Head) -> _Skin:
    """The source's skin registered onto the head by non-rigid ICP on its decimated copy (step 2)."""
    from .registration import TriangleSurface, nicp

    model = face.model
    source_points = model.points / head.scale
    parts = tuple(face.replaced_parts())
    vertices, triangles = skin_mesh(model, list(parts))
    rest = source_points[vertices]
    coarse_points, coarse_triangles = _coarse(rest, triangles)
    coarse = TriangleSurface(coarse_points, coarse_triangles)
    landmark_weights = _barycentric_matrix(coarse, source_points[[face.landmarks[key] for key in head.given]])
    registration = nicp(coarse_points, coarse_triangles, head.surface, landmark_weights, np.stack(list(head.given.values())))
    coarse_affines = registration.affines.reshape(-1, 12)
    affines = (_barycentric_matrix(coarse, rest) @ coarse_affines).reshape(-1, 4, 3)
    registered = _apply(affines, rest)
    normals = vertex_normals(registered, triangles)
    landing = head.surface.closest(registered, normals, 0.5)
    on_head = (~landing.on_border & (landing.distance < ON_HEAD_DISTANCE * float(np.linalg.norm(np.ptp(rest, axis=0))))
               & (np.einsum("ij,ij->i", landing.normals, normals) >= 0.5))
    log.info("adapt: registered %d source skin vertices, %.0f%% on the head", vertices.size, 100.0 * on_head.mean())
    if on_head.mean() < MIN_ON_HEAD:
        raise FaceModelError(f"only {100.0 * on_head.mean():.0f}% of the source's skin lies on the head after registration: check the landmarks")
    position = np.full(model.vertex_count, -1, dtype=np.int64)
    position[vertices] = np.arange(vertices.size)
    return _Skin(parts, vertices, position, rest, triangles, affines, coarse, coarse_affines)


def _correspond(face: SourceFace, head: _Head, skin: _Skin) -> _Fit:
    """Where each head vertex lies on the registered source skin, and the local rotation there (step 3)."""
    from .registration import TriangleSurface

    head_normals = vertex_normals(head.points, head.triangles)
    registered = TriangleSurface(_apply(skin.affines, skin.rest), skin.triangles)
    closest = registered.closest(head.points, head_normals, 0.5)
    corners = skin.triangles[closest.triangle]
    rotations = _rotations(np.einsum("qc,qcij->qij", closest.barycentric, skin.affines[corners][:, :, :3, :]))
    matcher = _GeodesicMatcher(skin.rest, skin.triangles, corners, closest.barycentric)
    return _Fit(face, head, skin, corners, closest.barycentric, rotations, matcher)


def _assemble(fit: _Fit, name: str) -> FaceModel:
    """The head with the source's inner parts moved onto it and the source's targets carried over (steps 3 and 4), before closure."""
    model, head, skin = fit.model, fit.head, fit.skin
    source_points = model.points / head.scale
    kept = [part for part in model.parts if part not in skin.parts]
    kept_vertices = np.concatenate([part.vertices for part in kept]) if kept else np.zeros(0, dtype=np.int64)
    kept_affines = (_barycentric_matrix(skin.coarse, source_points[kept_vertices]) @ skin.coarse_affines).reshape(-1, 4, 3)
    kept_points = _apply(kept_affines, source_points[kept_vertices])
    kept_rotations = _rotations(kept_affines[:, :3, :])
    count = head.points.shape[0]
    new_index = np.full(model.vertex_count, -1, dtype=np.int64)
    new_index[kept_vertices] = count + np.arange(kept_vertices.size)

    def carry(offsets: np.ndarray) -> np.ndarray:
        """Dense model offsets (source units) -> dense adapted offsets."""
        offsets = offsets / head.scale
        on_skin = np.einsum("qc,qcx->qx", fit.barycentric, offsets[skin.vertices][fit.corners])
        head_offsets = np.einsum("qx,qxy->qy", on_skin, fit.rotations)
        inner = np.einsum("qx,qxy->qy", offsets[kept_vertices], kept_rotations)
        return np.concatenate([head_offsets, inner])

    counts = np.concatenate([head.mesh.face_vertex_counts, *(model.face_vertex_counts[model.part_faces(part)] for part in kept)])
    indices = [head.mesh.face_vertex_indices]
    indices += [new_index[model.face_vertex_indices[face_corners(model.face_vertex_counts, model.part_faces(part))]] for part in kept]
    parts = (FacePart("Skin", "skin", np.arange(count), skin.parts[0].look),
             *(FacePart(part.name, part.kind, new_index[part.vertices], part.look) for part in kept))
    landmarks, regions = _labels(fit, new_index)
    metadata = {
        **dict(model.metadata),
        "source": f"{model.name} adapted onto {head.mesh.name}",
        "adaptedFrom": model.name,
        "adaptScale": f"{1.0 / head.scale:.6g}",
        "adaptCmPerUnit": f"{head.cm:g}",
    }
    return FaceModel(
        name,
        np.concatenate([head.points, kept_points]),
        counts,
        np.concatenate(indices),
        parts=parts,
        targets=tuple(_carry_target(target, model.vertex_count, carry) for target in model.targets),
        landmarks=landmarks,
        regions=regions,
        metadata=metadata,
    )


def _landmark_point(head: HeadMesh, name: str, value: int | np.ndarray) -> np.ndarray:
    if isinstance(value, (int, np.integer)):
        if not 0 <= int(value) < head.points.shape[0]:
            raise FaceModelError(f"landmark {name} = vertex {value} is outside the head's {head.points.shape[0]} vertices")
        return head.points[int(value)]
    point = np.asarray(value, dtype=np.float64)
    if point.shape != (3,) or not np.isfinite(point).all():
        raise FaceModelError(f"landmark {name} must be a vertex id or a finite [x, y, z]")
    return point


def _carry_target(target: FaceTarget, count: int, carry) -> FaceTarget:
    def dense(offsets: np.ndarray) -> np.ndarray:
        full = np.zeros((count, 3))
        full[target.indices] = offsets
        return carry(full)

    moved = dense(target.offsets)
    inbetweens = [(item.weight, dense(item.offsets)) for item in target.inbetweens]
    keep = np.abs(moved).max(axis=1) > DEFAULT_TOLERANCE
    for _, offsets in inbetweens:
        keep |= np.abs(offsets).max(axis=1) > DEFAULT_TOLERANCE
    indices = np.flatnonzero(keep)
    return FaceTarget(target.name, indices, moved[indices], tuple(Inbetween(w, offsets[indices]) for w, offsets in inbetweens))


class _GeodesicMatcher:
    """Head vertices for source skin vertices: the head vertex whose correspondence lies nearest along the source surface.

    Geodesic distance keeps a point of the upper lip on the upper lip even
    where the lips nearly touch, and a point of a lid on that lid.
    """

    def __init__(self, rest: np.ndarray, skin_triangles: np.ndarray, corners: np.ndarray, barycentric: np.ndarray) -> None:
        self.graph = _edge_graph(rest, skin_triangles)
        self.corners = corners
        self.barycentric = barycentric

    def distances(self, positions: np.ndarray | Sequence[int], limit: float = np.inf, predecessors: bool = False):
        """Geodesic distances (len(positions), skin vertices) on the source skin; unreached ones are 1e9."""
        from scipy.sparse.csgraph import dijkstra

        found = dijkstra(self.graph, directed=False, indices=np.asarray(positions, dtype=np.int64), limit=limit,
                         return_predecessors=predecessors)
        distance = found[0] if predecessors else found
        distance[~np.isfinite(distance)] = 1e9
        return found if predecessors else distance

    def match(self, positions: np.ndarray, limit: float = np.inf) -> np.ndarray:
        """The head vertex of each source skin position (an index into the replaced parts' vertices)."""
        positions = np.asarray(positions, dtype=np.int64)
        if positions.size == 0:
            return np.zeros(0, dtype=np.int64)
        found = []
        for position, row in zip(positions, self.distances(positions, limit)):
            score = np.einsum("qc,qc->q", self.barycentric, row[self.corners])
            if score.min() > 1e8 and np.isfinite(limit):  # no head vertex lands within the limit: search the whole skin
                score = np.einsum("qc,qc->q", self.barycentric, self.distances([position])[0][self.corners])
            found.append(int(np.argmin(score)))
        return np.array(found, dtype=np.int64)


def _labels(fit: _Fit, new_index: np.ndarray) -> tuple[dict[str, int], dict[str, np.ndarray]]:
    """Landmarks and regions of the adapted model.

    A landmark on a replaced part goes to the head vertex whose
    correspondence lies nearest to it along the source surface
    (:class:`_GeodesicMatcher`).
    """
    model, face = fit.model, fit.face
    replaced = np.zeros(model.vertex_count, dtype=bool)
    for part in fit.skin.parts:
        replaced[part.vertices] = True
    names = {**dict(model.landmarks), **{key: value for key, value in face.landmarks.items() if key in LANDMARK_NAMES or key in EYELIDS}}
    on_skin = [key for key, vertex in names.items() if replaced[vertex]]
    landmarks = {key: int(new_index[vertex]) for key, vertex in names.items() if not replaced[vertex]}
    if on_skin:
        for key, vertex in zip(on_skin, fit.matcher.match(fit.skin.position[[names[key] for key in on_skin]])):
            landmarks[key] = int(vertex)
    regions = {}
    for key, vertices in model.regions.items():
        inside = vertices[~replaced[vertices]]
        if inside.size:
            regions[key] = new_index[inside]
    return landmarks, regions


#: Samples along each half of a lip contour and along each lid rim (between the corners).
CONTOUR_SAMPLES = 4


def _resample(chain: np.ndarray, rest: np.ndarray, count: int) -> np.ndarray:
    """``count`` + 1 entries of a vertex chain, evenly spaced by arc length, both ends kept."""
    steps = np.linalg.norm(np.diff(rest[chain], axis=0), axis=1)
    length = np.concatenate([[0.0], np.cumsum(steps)])
    goals = np.linspace(0.0, length[-1], count + 1)
    picked = chain[np.clip(np.searchsorted(length, goals), 0, chain.size - 1)]
    picked[0], picked[-1] = chain[0], chain[-1]
    return picked


def _path(predecessors: np.ndarray, start: int, end: int) -> np.ndarray:
    """The shortest-path chain from ``start`` (the search's source) to ``end``."""
    chain = [end]
    while chain[-1] != start and chain[-1] >= 0 and len(chain) <= predecessors.size:
        chain.append(int(predecessors[chain[-1]]))
    return np.array(chain[::-1], dtype=np.int64) if chain[-1] == start else np.array([start, end], dtype=np.int64)


def _source_lips(fit: _Fit) -> tuple[np.ndarray, np.ndarray] | None:
    """Upper and lower inner-lip chains on the source skin (skin positions): corner, samples, centre, samples, corner."""
    model, position, rest, matcher = fit.model, fit.skin.position, fit.skin.rest, fit.matcher
    names = ("mouthCornerRight", "upperLipCentre", "lowerLipCentre", "mouthCornerLeft")
    if not all(name in model.landmarks and position[model.landmarks[name]] >= 0 for name in names):
        return None
    right, upper, lower, left = (int(position[model.landmarks[name]]) for name in names)
    _, predecessors = matcher.distances([upper, lower], predecessors=True)
    chains = []
    for row, centre in enumerate((upper, lower)):
        first = _resample(_path(predecessors[row], centre, right), rest, CONTOUR_SAMPLES)[::-1]
        second = _resample(_path(predecessors[row], centre, left), rest, CONTOUR_SAMPLES)
        chains.append(np.concatenate([first, second[1:]]))
    return chains[0], chains[1]


def _border_loops(triangles: np.ndarray) -> list[np.ndarray]:
    """The open-border loops of a triangle mesh, each an ordered vertex cycle."""
    neighbours = edge_neighbours(border_edges(triangles))
    seen: set[int] = set()
    loops = []
    for start, around in neighbours.items():
        if start in seen or len(around) != 2:
            continue
        loop, previous, current = [start], -1, start
        seen.add(start)
        while True:
            following = [vertex for vertex in neighbours[current] if vertex != previous]
            if not following or len(neighbours[following[0]]) != 2:
                break
            previous, current = current, following[0]
            if current == start:
                loops.append(np.array(loop, dtype=np.int64))
                break
            if current in seen:
                break
            seen.add(current)
            loop.append(current)
    return loops


def _head_eyes(points: np.ndarray, triangles: np.ndarray, corners: Mapping[str, tuple[np.ndarray, np.ndarray]]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per eye side, the head's own lid rims: the two arcs of the open border (an eye hole) that runs through both corners.

    ``corners``: per side, the (inner, outer) corner positions. An eye whose
    opening is filled (no border passes its corners) gets no rims.
    """
    loops = _border_loops(triangles)
    eyes: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for side, (inner, outer) in corners.items():
        width = float(np.linalg.norm(inner - outer))
        for loop in loops:
            if loop.size < 6:
                continue
            ends = [int(np.argmin(np.linalg.norm(points[loop] - corner, axis=1))) for corner in (inner, outer)]
            if ends[0] == ends[1] or max(float(np.linalg.norm(points[loop[end]] - corner)) for end, corner in zip(ends, (inner, outer))) > 0.15 * width:
                continue
            if np.ptp(points[loop, 0]) > 1.5 * width:  # the face's outer border, not an eye hole
                continue
            rolled = np.roll(loop, -ends[0])
            cut = (ends[1] - ends[0]) % loop.size
            one = rolled[: cut + 1]
            other = np.concatenate([rolled[cut:], rolled[:1]])[::-1]
            upper, lower = sorted((one, other), key=lambda arc: -float(points[arc, 1].mean()))
            eyes[side] = (_resample(upper, points, 2 * CONTOUR_SAMPLES), _resample(lower, points, 2 * CONTOUR_SAMPLES))
            break
    return eyes


def _distinct(chain: np.ndarray) -> np.ndarray:
    """The chain without repeats of the entry before."""
    return chain[np.r_[True, chain[1:] != chain[:-1]]]


def _edge_graph(points: np.ndarray, triangles: np.ndarray) -> sp.csr_matrix:
    """The triangles' edges as a sparse graph weighted by their lengths (each edge once, smaller vertex first)."""
    import scipy.sparse as sp

    edges = unique_edges(triangles)
    lengths = np.linalg.norm(points[edges[:, 0]] - points[edges[:, 1]], axis=1)
    return sp.csr_matrix((lengths, (edges[:, 0], edges[:, 1])), shape=(points.shape[0], points.shape[0]))


def _head_path(points: np.ndarray, triangles: np.ndarray, stops: np.ndarray) -> np.ndarray:
    """The shortest edge path on the head through ``stops`` in order."""
    from scipy.sparse.csgraph import dijkstra

    _, predecessors = dijkstra(_edge_graph(points, triangles), directed=False, indices=np.asarray(stops[:-1], dtype=np.int64), return_predecessors=True)
    pieces = [_path(predecessors[number], int(stops[number]), int(stops[number + 1])) for number in range(len(stops) - 1)]
    return np.concatenate([pieces[0], *(piece[1:] for piece in pieces[1:])])


def _source_eyes(fit: _Fit) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per eye side, the upper and lower lid rim on the source skin (skin positions), corner to corner.

    They run along the shortest paths on the source skin through the
    source's rim vertices (:attr:`SourceFace.rims`), resampled evenly.
    """
    face, position, rest, matcher = fit.face, fit.skin.position, fit.skin.rest, fit.matcher
    eyes: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for side, rims in face.rims.items():
        if not all(position[vertex] >= 0 for rim in rims for vertex in rim):
            continue
        chains = []
        for rim in rims:
            stops = position[np.asarray(rim, dtype=np.int64)]
            _, predecessors = matcher.distances(stops[:-1], predecessors=True)
            pieces = [_path(predecessors[number], int(stops[number]), int(stops[number + 1])) for number in range(stops.size - 1)]
            chain = np.concatenate([pieces[0], *(piece[1:] for piece in pieces[1:])])
            picked = set(_resample(chain, rest, 2 * CONTOUR_SAMPLES).tolist()) | set(stops.tolist())
            chains.append(np.array([vertex for vertex in dict.fromkeys(chain.tolist()) if vertex in picked], dtype=np.int64))
        eyes[side] = (chains[0], chains[1])
    return eyes


def _close(fit: _Fit, adapted: FaceModel, overlap: str) -> tuple[tuple[FaceTarget, ...], ClosureReport]:
    """The adapted model's targets with lips and lids closed explicitly on the head (:mod:`usdface.face.closure`, step 5)."""
    from .closure import LID_RADIUS, LIP_RADIUS, Contour, close

    head_points, head_triangles, head_landmarks = fit.head.points, fit.head.triangles, fit.head.given
    landmarks = adapted.landmarks
    limit = 0.25 * float(np.linalg.norm(np.ptp(fit.skin.rest, axis=0)))
    count = head_points.shape[0]
    lips = None
    chains = _source_lips(fit)
    if chains is not None:
        upper, lower = (fit.matcher.match(chain, limit) for chain in chains)
        # The head's own inner-lip line: shortest paths on the head from the corners (as given, else carried)
        # through the carried lip centres, so every head vertex along it is measured.
        for number, key in ((0, "mouthCornerRight"), (-1, "mouthCornerLeft")):
            if key in head_landmarks:
                corner = int(np.argmin(np.linalg.norm(head_points - head_landmarks[key], axis=1)))
                upper[number] = lower[number] = corner
        middle = upper.size // 2
        upper, lower = (_head_path(head_points, head_triangles, chain[[0, middle, -1]]) for chain in (upper, lower))
        width = float(np.linalg.norm(head_points[upper[0]] - head_points[upper[-1]]))
        pair = (landmarks.get("upperLipCentre", -1), landmarks.get("lowerLipCentre", -1))
        lips = Contour("lips", upper, lower, LIP_RADIUS * width, pair if pair[0] in upper[1:-1] and 0 <= pair[1] < count else None)
    corners: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for side in ("Left", "Right"):
        inner, outer = (f"eyeInnerCorner{side}", f"eyeOuterCorner{side}")
        if inner in head_landmarks and outer in head_landmarks:
            corners[side] = (np.asarray(head_landmarks[inner], dtype=np.float64), np.asarray(head_landmarks[outer], dtype=np.float64))
        elif all(key in landmarks and landmarks[key] < count for key in (inner, outer)):
            corners[side] = (head_points[landmarks[inner]], head_points[landmarks[outer]])
    # The lid rims: the head's own eye holes, unless the source's eye holes are no lid rims (they stay open
    # on its blink, as ICT-FaceKit's socket borders do); else the source's rims carried onto the head.
    rims = _head_eyes(head_points, head_triangles, corners)
    for side in _socket_borders(fit):
        rims.pop(side, None)
    own_gaps = {}
    for side, (upper_rim, lower_rim) in _source_eyes(fit).items():
        if side not in rims:
            rims[side] = (_distinct(fit.matcher.match(upper_rim, limit)), _distinct(fit.matcher.match(lower_rim, limit)))
            own_gaps[side] = _source_lid_gaps(fit, (upper_rim, lower_rim))
    eyes = {}
    for side, (upper, lower) in rims.items():
        width = float(np.linalg.norm(head_points[upper[0]] - head_points[upper[-1]]))
        pair = (landmarks.get(f"upperLid{side}", -1), landmarks.get(f"lowerLid{side}", -1))
        eyes[side] = Contour(f"eye{side}", upper, lower, LID_RADIUS * width, pair if pair[0] in upper[1:-1] and 0 <= pair[1] < count else None,
                             own_gaps.get(side))
    probe = None
    if "upperLipCentre" in landmarks and "lowerLipCentre" in landmarks:
        probe = (landmarks["upperLipCentre"], landmarks["lowerLipCentre"])
        if max(probe) >= count:
            probe = None
    return close(head_points, adapted.targets, adapted.vertex_count, lips, eyes, probe, _source_gaps(fit.model), overlap)


def _socket_borders(fit: _Fit) -> set[str]:
    """The eye sides whose source skin has an eye hole that its own blink leaves open: a socket's border, not the lid rim.

    (ICT-FaceKit's skin ends inside the eye socket; the built-in's lids have no border.)
    """
    from .closure import LID_GAP_MAX, blink_shapes

    model, face, skin = fit.model, fit.face, fit.skin
    corners: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for side in ("Left", "Right"):
        inner, outer = (face.landmarks.get(f"eyeInnerCorner{side}"), face.landmarks.get(f"eyeOuterCorner{side}"))
        if inner is not None and outer is not None and skin.position[inner] >= 0 and skin.position[outer] >= 0:
            corners[side] = (skin.rest[skin.position[inner]], skin.rest[skin.position[outer]])
    blinks = blink_shapes(model.target_names)
    open_sides = set()
    for side, (upper, lower) in _head_eyes(skin.rest, skin.triangles, corners).items():
        shape = next((name for name, sides in blinks.items() if side in sides), None)
        if shape is None:
            continue
        target = model.target(shape)
        offsets = np.zeros((model.vertex_count, 3))
        offsets[target.indices] = target.offsets
        closed = skin.rest + offsets[skin.vertices] / fit.head.scale
        middle = upper.size // 2
        if closed[upper[middle], 1] - closed[lower[middle], 1] > 10.0 * LID_GAP_MAX:
            open_sides.add(side)
    return open_sides


def _source_lid_gaps(fit: _Fit, chains: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray] | None:
    """The gaps (cm, head scale) the source's own blinks leave between these source rims (skin positions),
    by share of the way along them (:attr:`usdface.face.closure.Contour.own_gaps`)."""
    from .closure import Contour, _gaps, along, blink_shapes

    model, skin = fit.model, fit.skin
    shapes = blink_shapes(model.target_names)
    one_sided = [name for name, sides in shapes.items() if len(sides) == 1]
    names = one_sided if len(one_sided) >= 2 else [name for name, sides in shapes.items() if len(sides) == 2][:1]
    if not names:
        return None
    offsets = np.zeros((model.vertex_count, 3))
    for name in names:
        target = model.target(name)
        offsets[target.indices] += target.offsets
    posed = skin.rest + offsets[skin.vertices] / fit.head.scale
    return along(skin.rest, chains[0]), _gaps(posed, Contour("source", chains[0], chains[1], 1.0))


def _source_gaps(model: FaceModel) -> dict[str, float]:
    """Each lip-closing shape's signed lip gap (cm) on the source's own head (the MBP recipe's on an ARKit face)."""
    from ..visemes.recipes import resolve_recipe, viseme_recipes
    from .closure import lip_closing_shapes

    if not {"upperLipCentre", "lowerLipCentre"} <= set(model.landmarks):
        return {}
    shapes = {name: {name: 1.0} for name in lip_closing_shapes(model.target_names)}
    if "MBP" not in shapes:
        recipe = resolve_recipe(viseme_recipes()["MBP"], model.target_names)
        if recipe:
            shapes["MBP"] = recipe
    gaps = {}
    for name, weights in shapes.items():
        points = model.points.copy()
        for channel, weight in weights.items():
            target = model.target(channel)
            points[target.indices] += weight * target.offsets
        gaps[name] = float(model.lip_gap(points))
    return gaps
