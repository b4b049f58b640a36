"""Face landmarks found automatically: Mitsuba renders of the head, a 2D detector, rays back onto the mesh.

:class:`HeadCamera` renders triangle meshes from the front with the review
look and rig and lifts image points to the surface by casting camera rays
(``scene.ray_intersect``); :func:`usdface.face.detect.detect_68` finds the
68 iBUG / Multi-PIE landmarks on the renders. :func:`auto_landmarks` puts
the two together for :func:`usdface.face.adapt`: it turns the head until a
face is found, turns it to face the camera, detects again and returns the
PhotoFit landmarks (:data:`usdface.face.photofit_landmarks.MULTI_PIE`) as
positions on the head.

dlib and Mitsuba are imported when first used.
"""

from __future__ import annotations

import itertools
import logging
from collections.abc import Mapping, Sequence

import numpy as np

from usdface import mitsuba_setup
from usdface.errors import FaceModelError
from usdface.face.detect import Detection, detect_68
from usdface.face.photofit_landmarks import MULTI_PIE

from .camera import preset_view
from .geometry import head_frame
from .lights import load_rig, rig_emitters
from .looks import load_look
from .scene import FaceScene, PartMesh, SceneSettings

log = logging.getLogger(__name__)

#: Image size (pixels, square) of the renders the detector looks at.
DETECT_SIZE = 512
#: Samples per pixel of those renders.
DETECT_SPP = 8
#: Rays are this share of the head's radius thick when they slip through a hole (:func:`through_holes`).
HOLE_WIDTH = 0.04
#: A first hit this share of the head's radius behind the ray's front neighbours went through a hole.
HOLE_DEPTH = 0.2
#: Grey the renders are put on (the detector was trained on photographs, not on black).
BACKGROUND = 0.35
#: The landmarks that fix which way a found face looks (:func:`face_rotation`).
CORNERS = ("eyeOuterCornerLeft", "eyeOuterCornerRight", "mouthCornerLeft", "mouthCornerRight")


def to_srgb8(rgba: np.ndarray, background: float = BACKGROUND) -> np.ndarray:
    """A linear RGBA render over a grey background as 8-bit sRGB.

    >>> to_srgb8(np.array([[[1.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0]]], dtype=np.float32)).tolist()
    [[[255, 0, 0], [160, 160, 160]]]
    """
    alpha = rgba[..., 3:4]
    linear = np.clip(rgba[..., :3] + (1.0 - alpha) * background, 0.0, 1.0)
    srgb = np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * np.power(linear, 1.0 / 2.4) - 0.055)
    return np.rint(srgb * 255.0).astype(np.uint8)


class HeadCamera:
    """A Mitsuba scene of triangle meshes seen by the ``front`` preset camera; renders and casts rays.

    ``meshes`` are :class:`PartMesh` objects; ``frame`` is the points the
    camera is framed on (default: all mesh points). The meshes can be moved
    with :meth:`set_points` (same vertex counts).
    """

    def __init__(self, meshes: Sequence[PartMesh], size: int = DETECT_SIZE, spp: int = DETECT_SPP,
                 frame: np.ndarray | None = None, look: str = "default", rig: str = "studio") -> None:
        self.mi = mitsuba_setup.load()
        parts: dict[str, list[np.ndarray]] = {}
        for mesh in meshes:
            parts.setdefault(mesh.part, []).append(np.asarray(mesh.rest_points))
        if frame is not None:
            parts = {"skin": [np.asarray(frame)]}
        head = head_frame(parts, "Y")
        self.view = preset_view("front", head, 1.0)
        self.size = size
        self.scene = FaceScene(self.mi, meshes, load_look(look), self.view, rig_emitters(load_rig(rig), head, self.mi),
                               SceneSettings(size, size, spp, 1))

    def set_points(self, points: Mapping[str, np.ndarray]) -> None:
        """Move the named meshes."""
        self.scene.set_points(points)

    def image(self, seed: int = 0) -> np.ndarray:
        """The beauty render as 8-bit sRGB (size × size × 3)."""
        return to_srgb8(self.scene.render_beauty(seed))

    def rays(self, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """((k, 3) origins, (k, 3) unit directions) of the camera rays through pixel positions (x right, y down)."""
        mi = self.mi
        pixels = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
        # Pixel centres are at half-integers; dlib reports integer pixel indices.
        uv = (pixels + 0.5) / self.size
        ray, _ = self.scene.scene.sensors()[0].sample_ray(0.0, 0.0, mi.Point2f(uv[:, 0].tolist(), uv[:, 1].tolist()), mi.Point2f(0.5, 0.5))
        return np.asarray(ray.o, dtype=np.float64).reshape(3, -1).T, np.asarray(ray.d, dtype=np.float64).reshape(3, -1).T

    def lift(self, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """((k, 3) surface points, (k,) hit mask) where camera rays through pixel positions meet the meshes."""
        mi = self.mi
        origins, directions = self.rays(pixels)
        hit = self.scene.scene.ray_intersect(mi.Ray3f(mi.Point3f(*origins.T.tolist()), mi.Vector3f(*directions.T.tolist())))
        return np.asarray(hit.p, dtype=np.float64).reshape(3, -1).T, np.asarray(hit.is_valid(), dtype=bool).reshape(-1)


def through_holes(points: np.ndarray, origins: np.ndarray, directions: np.ndarray, hits: np.ndarray, valid: np.ndarray,
                  width: float, depth: float) -> tuple[np.ndarray, np.ndarray]:
    """Hits moved to the rim where a ray slips through a hole (an eye socket, the lip slit) or misses.

    The mesh points within ``width`` of a ray are its neighbours. Its first
    hit counts unless it lies more than ``depth`` behind the neighbour
    nearest the camera (or the ray misses); then the neighbour nearest the
    ray, among those within ``width`` of that front one's depth, is taken.
    Returns (points, valid).
    """
    hits = hits.copy()
    valid = valid.copy()
    for k in range(hits.shape[0]):
        along = (points - origins[k]) @ directions[k]
        off = np.linalg.norm(points - origins[k] - along[:, None] * directions[k], axis=1)
        near = np.flatnonzero((off < width) & (along > 0))
        if near.size == 0:
            continue
        front = float(along[near].min())
        if valid[k] and (hits[k] - origins[k]) @ directions[k] <= front + depth:
            continue
        rim = near[along[near] <= front + width]
        hits[k] = points[rim[np.argmin(off[rim])]]
        valid[k] = True
    return hits, valid


def _rotation_candidates() -> list[np.ndarray]:
    """The 24 axis-aligned rotations, the identity (Y up, facing +Z) first, then Z up facing -Y."""
    rotations = []
    for columns in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            rotation = np.zeros((3, 3))
            rotation[range(3), columns] = signs
            if np.linalg.det(rotation) > 0:
                rotations.append(rotation)
    z_up = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
    return sorted(rotations, key=lambda r: (not np.allclose(r, np.eye(3)), not np.allclose(r, z_up)))


def face_rotation(landmarks: Mapping[str, np.ndarray]) -> np.ndarray:
    """The rotation turning a face so it looks along +Z with Y up, from its eye and mouth corners.

    >>> marks = {"eyeOuterCornerLeft": np.array([0, 0, 3.0]), "eyeOuterCornerRight": np.array([0, 0, -3.0]),
    ...          "mouthCornerLeft": np.array([0, -5, 2.0]), "mouthCornerRight": np.array([0, -5, -2.0])}
    >>> (face_rotation(marks) @ np.array([0, 0, 3.0])).round(6).tolist()  # the subject's left goes to +X
    [3.0, 0.0, 0.0]
    """
    right_to_left = (landmarks["eyeOuterCornerLeft"] - landmarks["eyeOuterCornerRight"]
                     + landmarks["mouthCornerLeft"] - landmarks["mouthCornerRight"])
    eyes = (landmarks["eyeOuterCornerLeft"] + landmarks["eyeOuterCornerRight"]) / 2.0
    mouth = (landmarks["mouthCornerLeft"] + landmarks["mouthCornerRight"]) / 2.0
    x = right_to_left / np.linalg.norm(right_to_left)
    up = eyes - mouth
    y = up - np.dot(up, x) * x
    y /= np.linalg.norm(y)
    return np.stack([x, y, np.cross(x, y)])


def auto_landmarks(points: np.ndarray, triangles: np.ndarray, size: int = DETECT_SIZE) -> dict[str, np.ndarray]:
    """The PhotoFit landmarks (:data:`usdface.face.photofit_landmarks.MULTI_PIE`) of a head mesh, as positions in its frame.

    The head is tried in the 24 axis-aligned orientations (Y up facing +Z
    first) until the detector finds a face; it is then turned to face the
    camera squarely (:func:`face_rotation` of the first landmarks), rendered
    and detected again, and the landmarks' camera rays are cast onto it.
    A landmark finder for ``usdface.face.adapt(..., landmarks=auto_landmarks)``.
    """
    points = np.asarray(points, dtype=np.float64)
    centre = (points.min(axis=0) + points.max(axis=0)) / 2.0
    radius = float(np.linalg.norm(points - centre, axis=1).max())
    # A frame that holds the head in any orientation.
    sphere = centre + radius * np.array([[s * (k == a) for k in range(3)] for a in range(3) for s in (-1.0, 1.0)])
    mesh = PartMesh("/Head", "skin", np.asarray(triangles, dtype=np.uint32), points.astype(np.float32))
    camera = HeadCamera([mesh], size=size, frame=sphere)

    def look(rotation: np.ndarray) -> tuple[Detection | None, dict[str, np.ndarray]]:
        turned = (points - centre) @ rotation.T + centre
        camera.set_points({"/Head": turned})
        found = detect_68(camera.image())
        if found is None:
            return None, {}
        names = list(MULTI_PIE)
        pixels = found.points[[MULTI_PIE[name] for name in names]]
        hits, valid = camera.lift(pixels)
        hits, valid = through_holes(turned, *camera.rays(pixels), hits, valid, HOLE_WIDTH * radius, HOLE_DEPTH * radius)
        back = (hits - centre) @ rotation + centre
        return found, {name: back[k] for k, name in enumerate(names) if valid[k]}

    for rotation in _rotation_candidates():
        found, marks = look(rotation)
        if found is not None and all(name in marks for name in CORNERS):
            log.info("auto landmarks: a face found (score %.2f); turning it to the camera", found.score)
            found, square = look(face_rotation(marks))
            if found is not None and len(square) >= 5:
                log.info("auto landmarks: %d of %d found facing the camera (score %.2f)", len(square), len(MULTI_PIE), found.score)
                return square
            return marks
    raise FaceModelError("no face found in renders of the head from any axis-aligned direction: give a landmarks file")
