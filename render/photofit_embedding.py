"""PhotoFit's landmark model: the 68 landmarks embedded on the identity model as the detector sees them on renders.

:class:`HeadRenderer` renders ICT-FaceKit heads (every visible part, the
review look) with the ``front`` camera framed on the mean head and lifts
image points back onto the head. :func:`landmark_model` renders the mean
head and a head at ±:data:`CALIBRATION_AMPLITUDE` along each identity mode,
runs the detector on each and casts each landmark's camera ray onto that
head: the landmarks' positions, linear in the coefficients, cached in the
user cache folder. It is what :func:`usdface.face.photofit.fit_photo`
takes as ``landmark_model``.
"""

from __future__ import annotations

import logging
import os
import time

import numpy as np

from usdface.cache import files_key, load_entry, store_entry
from usdface.face.detect import detect_or_fail
from usdface.face.ict import import_ict, load_ict_arrays, part_split
from usdface.face.photofit_identity import SKIN_VERTICES, IdentityModel, LandmarkModel
from usdface.face.topology import faces_submesh

from .landmarks import HOLE_DEPTH, HOLE_WIDTH, HeadCamera, through_holes
from .scene import PartMesh

log = logging.getLogger(__name__)

#: Amplitude of the identity-mode heads rendered to embed the landmarks.
CALIBRATION_AMPLITUDE = 2.0
#: Renders for the embedding: size (pixels) and samples per pixel.
CALIBRATION_SIZE = 512
CALIBRATION_SPP = 8
CACHE_VERSION = "2"


class HeadRenderer:
    """Renders ICT-FaceKit heads (every part, the review look) with the ``front`` camera framed on the mean head.

    ``render(points, turn)`` takes the neutral's OBJ-order points and a
    rotation of the head about its centre; the camera stays put.
    """

    def __init__(self, ict_dir: str | os.PathLike[str], size: int = CALIBRATION_SIZE, spp: int = CALIBRATION_SPP) -> None:
        arrays = load_ict_arrays(ict_dir)
        generic = import_ict(ict_dir)
        self.split = part_split(arrays["counts"], arrays["indices"], arrays["points"].shape[0], arrays["points"])
        self.meshes: list[tuple[str, np.ndarray]] = []
        meshes = []
        for part in generic.parts:
            if part.look.opacity <= 0.0:
                continue
            vertices, triangles = faces_submesh(generic.face_vertex_counts, generic.face_vertex_indices, generic.part_faces(part))
            name = f"/{part.name}"
            meshes.append(PartMesh(name, part.kind, triangles.astype(np.uint32),
                                   generic.points[vertices].astype(np.float32), part.look.diffuse, part.look.opacity))
            self.meshes.append((name, vertices))
        skin = arrays["points"][:SKIN_VERTICES]
        self.centre = (skin.min(axis=0) + skin.max(axis=0)) / 2.0
        self.camera = HeadCamera(meshes, size=size, spp=spp, frame=skin)

    def pose(self, points: np.ndarray, turn: np.ndarray) -> np.ndarray:
        """``points`` turned by ``turn`` about the mean head's centre."""
        return (points - self.centre) @ np.asarray(turn).T + self.centre

    def render(self, points: np.ndarray, turn: np.ndarray | None = None, seed: int = 0) -> np.ndarray:
        """An 8-bit RGB render of the head at ``points`` (OBJ order), turned by ``turn`` about its centre."""
        posed = points if turn is None else self.pose(points, turn)
        expanded = self.split.expand(posed)
        self.camera.set_points({name: expanded[vertices] for name, vertices in self.meshes})
        return self.camera.image(seed)

    def lift(self, pixels: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Surface points (and a hit mask) where camera rays through ``pixels`` meet the head last rendered at ``points``.

        A ray that slips into the mouth or an eye socket takes the skin point on the hole's rim (:func:`through_holes`).
        """
        hits, valid = self.camera.lift(pixels)
        skin = points[:SKIN_VERTICES]
        radius = float(np.linalg.norm(skin - self.centre, axis=1).max())
        return through_holes(skin, *self.camera.rays(pixels), hits, valid, HOLE_WIDTH * radius, HOLE_DEPTH * radius)


def landmark_model(identity: IdentityModel, use_cache: bool = True) -> LandmarkModel:
    """The landmarks embedded on the identity model as the detector sees them (see the module docstring); cached."""
    directory = identity.directory
    sources = [directory / "generic_neutral_mesh.obj", *sorted(directory.glob("identity[0-9][0-9][0-9].obj"))]
    key = files_key("photofit-landmarks", sources, f"{CACHE_VERSION}-{CALIBRATION_SIZE}-{CALIBRATION_SPP}-{CALIBRATION_AMPLITUDE}")
    if use_cache:
        cached = load_entry(key)
        if cached is not None:
            return LandmarkModel(cached["base"], cached["jacobian"], cached["valid"].astype(bool))
    started = time.perf_counter()
    renderer = HeadRenderer(directory)

    def embed(points: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray]:
        image = renderer.render(points)
        pixels = detect_or_fail(image, f"the render of {what}")
        return renderer.lift(pixels, points)

    base, valid = embed(identity.neutral, "the mean head")
    jacobian = np.zeros((identity.size, 68, 3))
    for k in range(identity.size):
        coefficients = np.zeros(identity.size)
        coefficients[k] = CALIBRATION_AMPLITUDE
        ahead, ok_ahead = embed(identity.head(coefficients), f"identity mode {k}")
        behind, ok_behind = embed(identity.head(-coefficients), f"identity mode {k}")
        valid &= ok_ahead & ok_behind
        jacobian[k] = (ahead - behind) / (2.0 * CALIBRATION_AMPLITUDE)
    log.info("photofit: embedded the landmarks on %d renders in %.1f s", 1 + 2 * identity.size, time.perf_counter() - started)
    result = LandmarkModel(base, jacobian, valid)
    if use_cache:
        store_entry(key, {"base": base, "jacobian": jacobian, "valid": valid})
    return result
