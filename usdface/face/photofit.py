"""A head from photographs (a PhotoFit analogue): the ICT-FaceKit identity model fitted to detected landmarks.

:func:`fit_photo` takes a front photograph (and optionally a profile) and
returns a :class:`FitResult`: the fitted head as a face model with the 53
ARKit expression shapes carried over by eq. 7.3, the estimated camera of
each photograph, the landmark residuals and the time taken.

- **Identity model.** ICT-FaceKit's ten identity heads are its first ten
  PCA modes about the generic neutral (the differences
  identity_k − neutral are orthogonal): head(c) = neutral + Σ c_k
  (identity_k − neutral), the neutral being the model's mean head.
  The coefficients have a unit Gaussian prior (identity k is c_k = 1).
- **Landmark model.** dlib's 68 points are not fixed vertices: the
  detector sees an eye corner or the mouth's outline where the rendered
  face shows it, and that place slides over the mesh as the head changes.
  So the landmarks are embedded the way the detector sees them
  (:func:`landmark_model`): the mean head and a head along each identity
  mode are rendered from the front with the review look, the detector is
  run on each, and each landmark's camera ray is cast onto that head. The
  landmarks' 3D positions are then linear in c: L(c) = L_0 + Σ c_k J_k.
  Only the inner points (brows, eyes, nose, mouth: iBUG 17-67) are used;
  the jaw contour (0-16) is a silhouette that slides with pose as well.
  The embedding is cached in the user cache folder.
- **Outlines.** The subject's outline (pixels unlike the background,
  read from the image border; edges placed to a fraction of a pixel by the
  edge pixels' coverage) is matched, row by row, to the outline of the
  current head: per row the projected skin edge furthest left or right
  that crosses it (correspondences re-found each round, so they slide
  over the mesh). On the front photograph from the top of the head (or
  the brows, ``outline="face"``) down to the chin; on a profile from the
  top of the head down to the chin, both sides (the face's profile and
  the back of the head).
- **Camera and fit.** A pinhole camera per photograph (rotation,
  translation; one focal length, principal point at the image centre) and
  c are solved jointly by regularised non-linear least squares
  (:func:`scipy.optimize.least_squares`, soft-L1 loss, Tikhonov on c, a
  weak prior on the field of view): first the landmarks alone from a
  scaled-orthographic start, then a profile camera from the front one
  turned 90° either way (the better kept), then everything with the
  outlines.

The head's absolute size cannot be seen in a photograph (a head twice the
size twice as far away looks the same); it comes from the identity model,
whose first mode couples size to shape.
"""

from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ConfigurationError, FaceModelError, InputFileError
from .model import FaceModel, triangulate

log = logging.getLogger(__name__)

#: The models :func:`fit_photo` can fit.
MODELS = ("ict",)
#: iBUG 68 numbers of the inner landmarks (brows, nose, eyes, mouth) used on a front photograph.
INNER = tuple(range(17, 68))
#: iBUG 68 numbers of the jaw contour.
JAW = tuple(range(17))
#: ICT-FaceKit vertex ranges: the full face area and the skin (face, head and neck) of the neutral OBJ.
FACE_VERTICES = 9409
SKIN_VERTICES = 11248
#: Landmark residual scale: pixels per unit of the image's height (a 512-pixel photo: about 2.6 px).
LANDMARK_SIGMA = 0.005
#: Prior weight on the identity coefficients (their prior standard deviation is 1): front only, and with a profile.
PRIOR_WEIGHT = 1.0
PRIOR_WEIGHT_PROFILE = 0.3
#: Field of view (vertical degrees) the fit starts from when none is given, and the spread of its prior (log).
FOV_GUESS = 30.0
FOV_LOG_SPREAD = 0.5
#: Amplitude of the identity-mode heads rendered to embed the landmarks.
CALIBRATION_AMPLITUDE = 2.0
#: Renders for the embedding: size (pixels) and samples per pixel.
CALIBRATION_SIZE = 512
CALIBRATION_SPP = 8
#: Gaussian blur (pixels per 512 of image height) before detection: render noise or sensor noise
#: moves dlib's points by about 2.7 px RMS on a 512-pixel image at 8 samples per pixel, 0.8 px once blurred.
DETECT_BLUR = 1.0
CACHE_VERSION = "2"
#: A pixel belongs to the subject when a channel differs from the background by more than this (8-bit).
FOREGROUND_THRESHOLD = 12
#: Outline correspondences: one per band of this share of the image height, re-found this many times.
SILHOUETTE_STEP = 0.006
SILHOUETTE_ROUNDS = 4
#: The subject covers at least this share of a photograph whose outline is used.
MIN_SUBJECT = 0.02
#: The subject's own contrast against the background is read this many pixels inside its outline.
EDGE_INSET = 3
#: ``outline`` choices: the landmarks whose rows the front outline is matched from, down to the chin (empty: the top of the head).
OUTLINES: dict[str, tuple[int, ...]] = {"head": (), "face": (19, 24), "none": ()}
#: Weight of an outline residual against a landmark's (outlines are steadier than dlib's points: 0.3-0.5 px RMS on renders).
SILHOUETTE_WEIGHT = 5.0
#: A front outline is trusted when, at the eyes, the subject is this many times as wide as the outer eye corners are
#: apart (a head is about 1.7 times; hair adds some) and stays inside the image; else hair or a busy background joins it.
OUTLINE_WIDTH_RANGE = (1.2, 3.0)
#: A fit has failed when its landmarks miss by more than this RMS (a share of the front photograph's height: 10 px at
#: 512, four times dlib's jitter), its estimated field of view lies outside these degrees, or an identity
#: coefficient lies further than this from the mean head (the prior's standard deviation is 1).
FAILED_LANDMARK_RMS = 0.02
PLAUSIBLE_FOV = (8.0, 75.0)
MAX_COEFFICIENT = 4.0


@dataclass(frozen=True)
class PhotoCamera:
    """A pinhole camera: x_cam = R·X + t (x right, y down, z forward), pixel = f·x_cam.xy / z + centre."""

    rotation: np.ndarray
    translation: np.ndarray
    focal: float
    width: int
    height: int

    @property
    def fov(self) -> float:
        """The vertical field of view in degrees."""
        return float(np.degrees(2.0 * np.arctan(self.height / 2.0 / self.focal)))

    def project(self, points: np.ndarray) -> np.ndarray:
        """(k, 2) pixel positions (x right, y down) of (k, 3) model points."""
        return project(points, self.rotation, self.translation, self.focal, (self.width, self.height))


@dataclass(frozen=True)
class FitResult:
    """What :func:`fit_photo` found: the head, its identity coefficients, the cameras, the residuals."""

    model: FaceModel
    coefficients: np.ndarray
    cameras: tuple[PhotoCamera, ...]
    residuals_px: dict[str, float]
    seconds: float
    points: np.ndarray = field(repr=False)  # the fitted neutral's OBJ-order points (26,719 × 3, cm)
    notes: tuple[str, ...] = ()  # what the fit chose not to trust (an outline it could not separate, a fit it fell back from)


@dataclass(frozen=True)
class IdentityModel:
    """The ICT-FaceKit identity space: neutral (n, 3) + Σ c_k modes[k] (K, n, 3), in OBJ vertex order (cm)."""

    directory: Path
    neutral: np.ndarray
    modes: np.ndarray
    triangles: np.ndarray  # skin triangles (OBJ vertex indices)

    def head(self, coefficients: np.ndarray) -> np.ndarray:
        coefficients = np.asarray(coefficients, dtype=np.float64)
        return self.neutral + np.tensordot(coefficients, self.modes[: coefficients.size], axes=1)

    @property
    def size(self) -> int:
        return int(self.modes.shape[0])


def identity_model(ict_dir: str | os.PathLike[str]) -> IdentityModel:
    """The identity model of an ICT-FaceKit FaceXModel folder."""
    from .ict import load_ict_arrays

    arrays = load_ict_arrays(ict_dir)
    if arrays["identities"].shape[0] == 0:
        raise InputFileError(f"{ict_dir} has no identityKKK.obj heads: the identity model needs them")
    counts, indices = arrays["counts"], arrays["indices"]
    starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
    skin_faces = np.flatnonzero(np.array([indices[s : s + c].max() < SKIN_VERTICES for s, c in zip(starts, counts)]))
    mask = np.repeat(np.isin(np.arange(counts.size), skin_faces), counts)
    triangles = triangulate(counts[skin_faces], indices[mask])
    neutral = arrays["points"].astype(np.float64)
    return IdentityModel(Path(ict_dir), neutral, arrays["identities"] - neutral, triangles)


def find_ict_dir(ict_dir: str | os.PathLike[str] | None) -> Path:
    """The FaceXModel folder: given, or ``$USDFACE_ICT_DIR``; a clear error when neither is there."""
    chosen = ict_dir if ict_dir is not None else os.environ.get("USDFACE_ICT_DIR")
    if not chosen:
        raise ConfigurationError("fitting the ICT-FaceKit model needs its FaceXModel folder: give --ict-dir (or set USDFACE_ICT_DIR)")
    path = Path(chosen)
    if not (path / "generic_neutral_mesh.obj").is_file():
        raise InputFileError(f"no ICT-FaceKit FaceXModel folder at {path} (generic_neutral_mesh.obj is missing)")
    return path


# ---------------------------------------------------------------- images


def read_photo(path: str | os.PathLike[str]) -> np.ndarray:
    """An image file as (h, w, 3) 8-bit RGB; :class:`InputFileError` when it is missing, unreadable or not an image."""
    import OpenImageIO as oiio

    path = Path(path)
    if not path.is_file():
        raise InputFileError(f"no photograph at {path}")
    try:
        with path.open("rb"):
            pass
    except OSError as exc:
        raise InputFileError(f"cannot read photograph {path}: {exc.strerror}") from exc
    image = oiio.ImageInput.open(str(path))
    if image is None:
        raise InputFileError(f"{path} is not an image OpenImageIO can read: {oiio.geterror() or 'unknown format'}")
    try:
        orientation = image.spec().get_int_attribute("Orientation", 1)
        pixels = image.read_image(oiio.UINT8)
        message = image.geterror()
    finally:
        image.close()
    if pixels is None or getattr(pixels, "size", 0) == 0:
        raise InputFileError(f"cannot decode photograph {path}: {message or 'no pixels'}")
    pixels = np.asarray(pixels, dtype=np.uint8)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    if pixels.shape[2] == 1:
        pixels = np.repeat(pixels, 3, axis=2)
    return np.ascontiguousarray(upright(pixels[:, :, :3], orientation))


def upright(pixels: np.ndarray, orientation: int) -> np.ndarray:
    """An image turned as its EXIF orientation (1-8) says it is to be shown.

    >>> a = np.arange(6).reshape(2, 3, 1)
    >>> upright(a, 6)[..., 0].tolist()  # stored turned 90° anticlockwise: shown turned back clockwise
    [[3, 0], [4, 1], [5, 2]]
    """
    turns = {
        2: lambda a: a[:, ::-1],
        3: lambda a: a[::-1, ::-1],
        4: lambda a: a[::-1],
        5: lambda a: a.transpose(1, 0, 2),
        6: lambda a: np.rot90(a, -1),
        7: lambda a: a[::-1, ::-1].transpose(1, 0, 2),
        8: lambda a: np.rot90(a, 1),
    }
    return turns[orientation](pixels) if orientation in turns else pixels


def _as_image(photo: str | os.PathLike[str] | np.ndarray) -> np.ndarray:
    if isinstance(photo, np.ndarray):
        image = np.asarray(photo)
        if image.ndim != 3 or image.shape[2] < 3 or image.shape[0] < 16 or image.shape[1] < 16:
            raise InputFileError(f"a photograph must be an (h, w, 3) RGB array, got shape {image.shape}")
        return np.ascontiguousarray(image[:, :, :3].astype(np.uint8))
    return read_photo(photo)


# ---------------------------------------------------------------- camera maths


def rodrigues(vector: np.ndarray) -> np.ndarray:
    """The rotation matrix of an axis-angle vector.

    >>> np.round(rodrigues(np.array([0.0, 0.0, np.pi / 2])) @ [1.0, 0.0, 0.0], 6).tolist()
    [0.0, 1.0, 0.0]
    """
    angle = float(np.linalg.norm(vector))
    if angle < 1e-12:
        return np.eye(3)
    axis = np.asarray(vector) / angle
    cross = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + np.sin(angle) * cross + (1.0 - np.cos(angle)) * cross @ cross


def axis_angle(rotation: np.ndarray) -> np.ndarray:
    """The axis-angle vector of a rotation matrix (inverse of :func:`rodrigues` for angles below π)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(rotation).as_rotvec()


def project(points: np.ndarray, rotation: np.ndarray, translation: np.ndarray, focal: float, size: tuple[int, int]) -> np.ndarray:
    camera = points @ rotation.T + translation
    depth = np.maximum(camera[:, 2:3], 1e-6)
    return focal * camera[:, :2] / depth + np.array([size[0] / 2.0, size[1] / 2.0])


#: Model frame (Y up, facing +Z) to camera frame (x right, y down, looking along +z) for a camera in front of the face.
FRONT = np.diag([1.0, -1.0, -1.0])


def _orthographic_start(model_points: np.ndarray, pixels: np.ndarray, focal: float, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """A rotation and translation from a scaled-orthographic fit (then put at the distance that scale implies)."""
    centre_model = model_points.mean(axis=0)
    centre_image = pixels.mean(axis=0)
    a = model_points - centre_model
    b = pixels - centre_image
    affine, *_ = np.linalg.lstsq(a, b, rcond=None)  # (3, 2): b ≈ a @ affine
    rows = affine.T  # (2, 3)
    scale = float(np.sqrt(np.linalg.norm(rows[0]) * np.linalg.norm(rows[1])))
    r1 = rows[0] / np.linalg.norm(rows[0])
    r2 = rows[1] - (rows[1] @ r1) * r1
    r2 /= np.linalg.norm(r2)
    rotation = np.stack([r1, r2, np.cross(r1, r2)])
    if np.linalg.det(rotation) < 0:
        rotation[2] *= -1
    depth = focal / scale
    offset = (centre_image - np.array([size[0] / 2.0, size[1] / 2.0])) * depth / focal
    translation = np.array([offset[0], offset[1], depth]) - rotation @ centre_model
    return rotation, translation


# ---------------------------------------------------------------- rendering the model


class HeadRenderer:
    """Renders ICT-FaceKit heads (every part, the review look) with the ``front`` camera framed on the mean head.

    ``render(points, turn)`` takes the neutral's OBJ-order points and a
    rotation of the head about its centre; the camera stays put. The
    camera's focal length in pixels is :attr:`focal`.
    """

    def __init__(self, ict_dir: str | os.PathLike[str], size: int = CALIBRATION_SIZE, spp: int = CALIBRATION_SPP) -> None:
        from usdface.render.scene import PartMesh

        from .detect import HeadCamera
        from .ict import import_ict, load_ict_arrays, part_split

        arrays = load_ict_arrays(ict_dir)
        generic = import_ict(ict_dir)
        self.split = part_split(arrays["counts"], arrays["indices"], arrays["points"].shape[0], arrays["points"])
        self.meshes: list[tuple[str, np.ndarray]] = []
        meshes = []
        for part in generic.parts:
            if part.look.opacity <= 0.0:
                continue
            faces = generic.part_faces(part)
            mask = np.repeat(np.isin(np.arange(generic.face_vertex_counts.size), faces), generic.face_vertex_counts)
            triangles = triangulate(generic.face_vertex_counts[np.sort(faces)], generic.face_vertex_indices[mask])
            vertices = np.unique(triangles)
            name = f"/{part.name}"
            meshes.append(PartMesh(name, part.kind, np.searchsorted(vertices, triangles).astype(np.uint32),
                                   generic.points[vertices].astype(np.float32), tuple(part.look.diffuse), part.look.opacity))
            self.meshes.append((name, vertices))
        skin = arrays["points"][:SKIN_VERTICES]
        self.centre = (skin.min(axis=0) + skin.max(axis=0)) / 2.0
        self.camera = HeadCamera(meshes, size=size, spp=spp, frame=skin)
        self.size = size
        from usdface.render.camera import PRESET_FOV

        self.focal = size / 2.0 / np.tan(np.radians(PRESET_FOV) / 2.0)

    def pose(self, points: np.ndarray, turn: np.ndarray) -> np.ndarray:
        return (points - self.centre) @ np.asarray(turn).T + self.centre

    def render(self, points: np.ndarray, turn: np.ndarray | None = None, seed: int = 0) -> np.ndarray:
        """An 8-bit RGB render of the head at ``points`` (OBJ order), turned by ``turn`` about its centre."""
        posed = points if turn is None else self.pose(points, turn)
        expanded = self.split.expand(posed)
        self.camera.set_points({name: expanded[vertices] for name, vertices in self.meshes})
        return self.camera.image(seed)

    def lift(self, pixels: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Surface points (and a hit mask) where camera rays through ``pixels`` meet the head last rendered at ``points``.

        A ray that slips into the mouth or an eye socket takes the skin point on the hole's rim (:func:`detect.through_holes`).
        """
        from .detect import HOLE_DEPTH, HOLE_WIDTH, through_holes

        hits, valid = self.camera.lift(pixels)
        skin = points[:SKIN_VERTICES]
        radius = float(np.linalg.norm(skin - self.centre, axis=1).max())
        return through_holes(skin, *self.camera.rays(pixels), hits, valid, HOLE_WIDTH * radius, HOLE_DEPTH * radius)


# ---------------------------------------------------------------- the landmark model


@dataclass(frozen=True)
class LandmarkModel:
    """The 68 landmarks' 3D positions as the detector sees them: base (68, 3) + Σ c_k jacobian[k]; ``valid`` (68,)."""

    base: np.ndarray
    jacobian: np.ndarray
    valid: np.ndarray

    def points(self, coefficients: np.ndarray) -> np.ndarray:
        coefficients = np.asarray(coefficients, dtype=np.float64)
        return self.base + np.tensordot(coefficients, self.jacobian[: coefficients.size], axes=1)


def smoothed(image: np.ndarray) -> np.ndarray:
    """The image blurred by :data:`DETECT_BLUR` pixels per 512 of its height (steadies the shape predictor)."""
    from scipy.ndimage import gaussian_filter

    sigma = DETECT_BLUR * image.shape[0] / 512.0
    return np.clip(np.rint(gaussian_filter(image.astype(np.float32), (sigma, sigma, 0.0))), 0, 255).astype(np.uint8)


def detect_or_fail(image: np.ndarray, what: str) -> np.ndarray:
    """dlib's 68 points (pixel indices) on ``image``, smoothed first and upsampled if need be; a clear error when there is no face."""
    from .detect import detect_68

    image = smoothed(image)
    found = detect_68(image)
    if found is None:
        found = detect_68(image, upsample=2)
    if found is None:
        raise FaceModelError(f"no face found in {what}")
    return found.points


def landmark_model(identity: IdentityModel, use_cache: bool = True) -> LandmarkModel:
    """The landmarks embedded on the identity model as the detector sees them (see the module docstring); cached."""
    from ..cache import files_key, load_entry, store_entry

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


# ---------------------------------------------------------------- silhouettes


def _difference(image: np.ndarray) -> np.ndarray:
    """Per pixel, the largest channel difference from the background (the median of the image's border)."""
    pixels = image.astype(np.float32)
    border = np.concatenate([pixels[0], pixels[-1], pixels[:, 0], pixels[:, -1]])
    return np.abs(pixels - np.median(border, axis=0)).max(axis=2)


def foreground(image: np.ndarray) -> np.ndarray:
    """The subject's mask: pixels unlike the background (the median of the image's border), largest blob, holes filled."""
    from scipy import ndimage

    difference = _difference(smoothed(image))
    mask = difference > FOREGROUND_THRESHOLD
    labels, found = ndimage.label(mask)
    if found == 0:
        return mask
    sizes = ndimage.sum(mask, labels, index=np.arange(1, found + 1))
    return ndimage.binary_fill_holes(labels == 1 + int(np.argmax(sizes)))


@dataclass(frozen=True)
class Outline:
    """Per image row, where the subject starts and ends (continuous x, sub-pixel; NaN on empty rows)."""

    left: np.ndarray
    right: np.ndarray

    @classmethod
    def of(cls, image: np.ndarray) -> Outline:
        """The outline of the image's subject (:func:`foreground`), its edges placed by the edge pixels' coverage."""
        mask = foreground(image)
        difference = _difference(image)
        rows = mask.any(axis=1)
        width = mask.shape[1]
        first = np.argmax(mask, axis=1)
        last = width - 1 - np.argmax(mask[:, ::-1], axis=1)
        index = np.arange(mask.shape[0])

        def coverage(edge: np.ndarray, inward: int) -> np.ndarray:
            # The edge pixel mixes subject and background: its share of the subject's contrast, read a few pixels in.
            inside = np.clip(edge + inward * EDGE_INSET, 0, width - 1)
            contrast = np.maximum(difference[index, inside], 1.0)
            outside = np.clip(edge - inward, 0, width - 1)
            share = np.clip((difference[index, edge] + difference[index, outside]) / contrast, 0.0, 2.0)
            return share

        left = np.where(rows, first + 1.0 - coverage(first, 1), np.nan)
        right = np.where(rows, last + coverage(last, -1), np.nan)
        return cls(left.astype(np.float64), right.astype(np.float64))

    def at(self, side: str, y: np.ndarray) -> np.ndarray:
        """The outline's x on ``side`` ("left" or "right") at continuous rows ``y`` (linear between row centres)."""
        values = self.left if side == "left" else self.right
        index = np.clip(np.asarray(y) - 0.5, 0.0, values.size - 1.0)
        low = np.floor(index).astype(np.int64)
        high = np.minimum(low + 1, values.size - 1)
        weight = index - low
        return (1.0 - weight) * values[low] + weight * values[high]

    @property
    def rows(self) -> tuple[int, int]:
        filled = np.flatnonzero(np.isfinite(self.left))
        return int(filled[0]), int(filled[-1]) + 1


def skin_edges(triangles: np.ndarray) -> np.ndarray:
    """The unique (a, b) edges of triangles."""
    edges = np.sort(np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]]), axis=1)
    return np.unique(edges, axis=0)


def outline_crossings(projected: np.ndarray, edges: np.ndarray, side: str, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the projected mesh's outline crosses each of ``rows``: the edge furthest to ``side`` that crosses it.

    Returns (rows kept, (k, 2) edges, (k,) weights w), the crossing being
    (1 − w)·a + w·b of the edge's projected ends.
    """
    ya = projected[edges[:, 0], 1]
    yb = projected[edges[:, 1], 1]
    low = np.minimum(ya, yb)
    high = np.maximum(ya, yb)
    kept, chosen, weights = [], [], []
    for row in rows:
        crossing = np.flatnonzero((low <= row) & (high > row))
        if crossing.size == 0:
            continue
        w = (row - ya[crossing]) / (yb[crossing] - ya[crossing])
        x = (1.0 - w) * projected[edges[crossing, 0], 0] + w * projected[edges[crossing, 1], 0]
        best = int(np.argmax(x) if side == "right" else np.argmin(x))
        kept.append(row)
        chosen.append(edges[crossing[best]])
        weights.append(w[best])
    if not kept:
        return np.zeros(0), np.zeros((0, 2), dtype=np.int64), np.zeros(0)
    return np.asarray(kept), np.asarray(chosen, dtype=np.int64), np.asarray(weights)


# ---------------------------------------------------------------- fitting


def _default_focal(height: int, fov: float | None) -> float:
    return height / 2.0 / np.tan(np.radians(fov if fov is not None else FOV_GUESS) / 2.0)


def turn_y(degrees: float) -> np.ndarray:
    """The rotation by ``degrees`` about +Y (the head's vertical axis); +90 turns the face (+Z) to +X."""
    angle = np.radians(degrees)
    return np.array([[np.cos(angle), 0.0, np.sin(angle)], [0.0, 1.0, 0.0], [-np.sin(angle), 0.0, np.cos(angle)]])


@dataclass
class _View:
    """One photograph in the fit: its size, outline, detected landmarks (front only) and the silhouette terms."""

    width: int
    height: int
    outline: Outline | None
    landmarks: np.ndarray | None  # (k, 2) observed, for INNER landmarks in ``use``
    sides: tuple[str, ...]  # outline sides matched ("left", "right")
    row_marks: tuple[tuple[int, ...], tuple[int, ...]]  # landmark numbers bounding the matched rows (top: none = the top of the head; bottom)
    chosen: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)  # side: (edges, weights) of the crossings


def fit_photo(
    front: str | os.PathLike[str] | np.ndarray,
    profile: str | os.PathLike[str] | np.ndarray | None = None,
    model: str = "ict",
    ict_dir: str | os.PathLike[str] | None = None,
    fov: float | None = None,
    prior_weight: float | None = None,
    modes: int | None = None,
    outline: str = "head",
    visemes: str = "arkit",
) -> FitResult:
    """Fit the ICT-FaceKit identity model to a front photograph (and a profile); see the module docstring.

    ``front``/``profile``: image files or (h, w, 3) RGB arrays; the two
    are taken with the same camera (focal length). ``fov``: its vertical
    field of view in degrees when known (default: estimated).
    ``prior_weight`` scales the Tikhonov term on the coefficients (default:
    :data:`PRIOR_WEIGHT`, :data:`PRIOR_WEIGHT_PROFILE` with a profile);
    ``modes`` limits how many identity modes are fitted. ``outline``: how
    much of the front photograph's outline is matched: ``"head"`` from the
    top of the head to the chin, ``"face"`` from the brows (for hair that
    hides the head's shape), ``"none"``. ``visemes`` as for
    :func:`usdface.face.import_ict`.
    """
    from .detect import _dlib_models

    started = time.perf_counter()
    if model not in MODELS:
        raise FaceModelError(f"model must be one of {', '.join(MODELS)}, got {model!r}")
    if outline not in OUTLINES:
        raise FaceModelError(f"outline must be one of {', '.join(OUTLINES)}, got {outline!r}")
    if fov is not None and not 1.0 <= fov <= 150.0:
        raise FaceModelError(f"the field of view must be 1-150 degrees, got {fov}")
    if prior_weight is None:
        prior_weight = PRIOR_WEIGHT if profile is None else PRIOR_WEIGHT_PROFILE
    front_image = _as_image(front)
    profile_image = _as_image(profile) if profile is not None else None
    if profile_image is not None and foreground(profile_image).sum() < MIN_SUBJECT * profile_image.shape[0] * profile_image.shape[1]:
        raise FaceModelError("no head found in the profile photograph (nothing stands out from its background)")
    directory = find_ict_dir(ict_dir)
    _dlib_models()  # a clear error now when the detector is not installed
    identity = identity_model(directory)
    count = identity.size if modes is None else max(0, min(int(modes), identity.size))
    marks = landmark_model(identity)
    # dlib gives pixel indices; pixel centres are at half-integers.
    pixels = detect_or_fail(front_image, "the front photograph") + 0.5
    use = np.array([k for k in INNER if marks.valid[k]])
    height, width = front_image.shape[:2]
    notes: list[str] = []
    front_outline = None
    if outline != "none":
        front_outline = Outline.of(front_image)
        problem = front_outline_problem(front_image, front_outline, pixels)
        if problem is not None:
            notes.append(f"the front outline was not used: {problem}")
            front_outline, outline = None, "none"
    views = [_View(width, height, front_outline, pixels[use], ("left", "right"), (OUTLINES[outline], (8,)))]
    if profile_image is not None:
        profile_outline = Outline.of(profile_image)
        problem = _runs_off_the_image(profile_outline, profile_image.shape[1])
        if problem is None:
            views.append(_View(profile_image.shape[1], profile_image.shape[0], profile_outline, None, ("left", "right"), ((), (8,))))
        else:
            notes.append(f"the profile photograph was not used: its subject {problem}")
    fitter = _Fitter(identity, marks, use, views, count, fov, prior_weight)
    solution = fitter.solve()
    failure = fitter.failure(solution)
    if failure is not None and (len(views) > 1 or front_outline is not None):
        # The outlines pulled the head away from the landmarks: fit the front landmarks alone.
        notes.append(f"fitted to the front landmarks alone: with the outlines {failure}")
        views = [_View(width, height, None, pixels[use], ("left", "right"), (OUTLINES["none"], (8,)))]
        fitter = _Fitter(identity, marks, use, views, count, fov, prior_weight)
        solution = fitter.solve()
        failure = fitter.failure(solution)
    if failure is not None:
        raise FaceModelError(f"cannot fit a head to the front photograph: {failure}; is it a frontal photograph of one face?")
    coefficients = fitter.coefficients(solution)
    cameras = tuple(fitter.cameras(solution))
    residuals_px = fitter.report(solution)
    full = np.zeros(identity.size)
    full[:count] = coefficients
    head = identity.head(full)
    from .ict import import_ict

    face = import_ict(directory, pca=full.tolist(), visemes=visemes)
    face = face.with_changes(name="photofit", metadata={**face.metadata, "photofit": "fitted to photographs",
                                                        "photofitFovDegrees": f"{cameras[0].fov:.3g}"})
    return FitResult(face, full, cameras, residuals_px, time.perf_counter() - started, head, tuple(notes))


def front_outline_problem(image: np.ndarray, outline: Outline, pixels: np.ndarray) -> str | None:
    """Why the front photograph's outline cannot be trusted (None when it can): see :data:`OUTLINE_WIDTH_RANGE`.

    ``pixels``: the detected 68 landmarks (iBUG numbering).
    """
    height, width = image.shape[:2]
    if foreground(image).sum() < MIN_SUBJECT * width * height:
        return "the subject does not stand out from the background"
    corners = pixels[[36, 45]]
    row = int(np.clip(np.round(corners[:, 1].mean()), 0, height - 1))
    left, right = outline.left[row], outline.right[row]
    if not (np.isfinite(left) and np.isfinite(right)):
        return "nothing stands out from the background at the eyes"
    if left <= 1.0 or right >= width - 1.0:
        return "at the eyes the subject runs off the image (hair or a busy background joins it)"
    ratio = (right - left) / max(float(np.linalg.norm(corners[1] - corners[0])), 1.0)
    low, high = OUTLINE_WIDTH_RANGE
    if not low <= ratio <= high:
        return f"at the eyes the subject is {ratio:.1f} times as wide as the eyes are apart (a head: {low}-{high}); hair or the background joins it"
    return None


def _runs_off_the_image(outline: Outline, width: int) -> str | None:
    """Why a profile's outline cannot be trusted: it touches the image's sides over its middle rows (None when it does not)."""
    top, bottom = outline.rows
    middle = np.arange(top + (bottom - top) // 3, bottom - (bottom - top) // 3)
    left, right = outline.left[middle], outline.right[middle]
    if not np.isfinite(left).any() or (np.nanmin(left) <= 1.0 or np.nanmax(right) >= width - 1.0):
        return "runs off the image (hair or a busy background joins it)"
    return None


class _Fitter:
    """The joint least-squares problem: per view a camera (rotation, translation), one focal length, c."""

    def __init__(self, identity: IdentityModel, marks: LandmarkModel, use: np.ndarray, views: list[_View], count: int,
                 fov: float | None, prior_weight: float) -> None:
        self.identity = identity
        self.marks = marks
        self.use = use
        self.views = views
        self.count = count
        self.fit_focal = fov is None
        self.prior_weight = prior_weight
        front = views[0]
        self.focal0 = _default_focal(front.height, fov)
        self.scale = LANDMARK_SIGMA * front.height
        skin = identity.neutral[:SKIN_VERTICES]
        self.skin_modes = identity.modes[:count, :SKIN_VERTICES]
        self.skin_neutral = skin
        self.edges = skin_edges(identity.triangles)

    # parameters: per view rotation (3) + translation (3), then log focal (1), then c
    def unpack(self, x: np.ndarray) -> tuple[list[tuple[np.ndarray, np.ndarray]], float, np.ndarray]:
        poses = []
        for number in range(len(self.views)):
            block = x[6 * number : 6 * number + 6]
            poses.append((rodrigues(block[:3]), block[3:6]))
        offset = 6 * len(self.views)
        focal = self.focal0 * float(np.exp(x[offset])) if self.fit_focal else self.focal0
        # The focal length and the distance move together (the face's size in the image stays).
        poses = [(rotation, translation * np.array([1.0, 1.0, focal / self.focal0])) for rotation, translation in poses]
        return poses, focal, x[offset + 1 : offset + 1 + self.count]

    def coefficients(self, x: np.ndarray) -> np.ndarray:
        return self.unpack(x)[2]

    def cameras(self, x: np.ndarray) -> list[PhotoCamera]:
        poses, focal, _ = self.unpack(x)
        return [PhotoCamera(rotation, translation, focal, view.width, view.height) for (rotation, translation), view in zip(poses, self.views)]

    def skin(self, coefficients: np.ndarray, vertices: np.ndarray | None = None) -> np.ndarray:
        if vertices is None:
            return self.skin_neutral + np.tensordot(coefficients, self.skin_modes, axes=1)
        return self.skin_neutral[vertices] + np.tensordot(coefficients, self.skin_modes[:, vertices], axes=1)

    def _crossings(self, chosen: tuple[np.ndarray, np.ndarray], coefficients: np.ndarray, rotation: np.ndarray,
                   translation: np.ndarray, focal: float, size: tuple[int, int]) -> np.ndarray:
        edges, weights = chosen
        ends = project(self.skin(coefficients, edges.reshape(-1)), rotation, translation, focal, size).reshape(-1, 2, 2)
        return (1.0 - weights)[:, None] * ends[:, 0] + weights[:, None] * ends[:, 1]

    def choose(self, x: np.ndarray) -> None:
        """Pick, per view, side and row, the skin edge on the outline of the current head (:func:`outline_crossings`)."""
        poses, focal, coefficients = self.unpack(x)
        skin = self.skin(coefficients)
        all_marks = self.marks.points(coefficients)
        for (rotation, translation), view in zip(poses, self.views):
            view.chosen = {}
            if view.outline is None:
                continue
            size = (view.width, view.height)
            projected = project(skin, rotation, translation, focal, size)
            if view.row_marks[0]:
                top = float(np.mean(project(all_marks[list(view.row_marks[0])], rotation, translation, focal, size)[:, 1]))
            else:  # from the top of the head
                top = view.outline.rows[0] + SILHOUETTE_STEP * view.height
            bottom = float(np.mean(project(all_marks[list(view.row_marks[1])], rotation, translation, focal, size)[:, 1]))
            top, bottom = max(top, 0.0), min(bottom, float(view.height))
            rows = np.arange(top, bottom, SILHOUETTE_STEP * view.height)
            for side in view.sides:
                kept, edges, weights = outline_crossings(projected, self.edges, side, rows)
                good = np.isfinite(view.outline.at(side, kept))
                view.chosen[side] = (edges[good], weights[good])

    def residuals(self, x: np.ndarray) -> np.ndarray:
        poses, focal, coefficients = self.unpack(x)
        parts = []
        for (rotation, translation), view in zip(poses, self.views):
            size = (view.width, view.height)
            if view.landmarks is not None:
                points = self.marks.points(coefficients)[self.use]
                parts.append(((project(points, rotation, translation, focal, size) - view.landmarks) / self.scale).reshape(-1))
            for side, chosen in (view.chosen.items() if view.outline is not None else ()):
                projected = self._crossings(chosen, coefficients, rotation, translation, focal, size)
                observed = view.outline.at(side, projected[:, 1])
                parts.append(SILHOUETTE_WEIGHT * np.nan_to_num(projected[:, 0] - observed) / self.scale)
        parts.append(np.sqrt(self.prior_weight) * coefficients)
        if self.fit_focal:
            parts.append(np.array([x[6 * len(self.views)] / FOV_LOG_SPREAD]))
        return np.concatenate(parts)

    def _least_squares(self, x: np.ndarray, free: np.ndarray | None = None) -> np.ndarray:
        from scipy.optimize import least_squares

        if free is None:
            return least_squares(self.residuals, x, loss="soft_l1", f_scale=2.0, x_scale="jac", max_nfev=50 * x.size).x

        def partial(y: np.ndarray) -> np.ndarray:
            full = x.copy()
            full[free] = y
            return self.residuals(full)

        result = x.copy()
        result[free] = least_squares(partial, x[free], loss="soft_l1", f_scale=2.0, x_scale="jac", max_nfev=50 * free.size).x
        return result

    def solve(self) -> np.ndarray:
        """Landmarks alone (front camera and c) from a scaled-orthographic start, then each profile's camera, then everything with the outlines."""
        front = self.views[0]
        rotation, translation = _orthographic_start(self.marks.base[self.use], front.landmarks, self.focal0, (front.width, front.height))
        x = np.concatenate([axis_angle(rotation), translation, np.zeros(6 * (len(self.views) - 1)), [0.0], np.zeros(self.count)])
        views, outline = self.views, front.outline
        self.views, front.outline = [front], None
        try:
            landmarks_only = np.concatenate([np.arange(6), np.arange(6 * len(views), x.size)])
            x[landmarks_only] = self._least_squares(x[landmarks_only])
        finally:
            self.views, front.outline = views, outline
        for number in range(1, len(self.views)):
            x = self._start_profile(x, number)
        if any(view.outline is not None for view in self.views):
            for _ in range(SILHOUETTE_ROUNDS):
                self.choose(x)
                x = self._least_squares(x)
        return x

    def _start_profile(self, x: np.ndarray, number: int) -> np.ndarray:
        """The profile camera: the front camera turned 90° either way, scaled and moved onto the outline; the better side kept."""
        view = self.views[number]
        poses, focal, coefficients = self.unpack(x)
        front_rotation = poses[0][0]
        skin = self.skin(coefficients)
        top, bottom = view.outline.rows
        best = None
        rows = np.arange(top, bottom)
        box = np.array([np.nanmin(view.outline.left[rows]), top, np.nanmax(view.outline.right[rows]), bottom], dtype=np.float64)
        size = (view.width, view.height)
        for turn in (90.0, -90.0):
            rotation = front_rotation @ turn_y(turn)
            centre = skin.mean(axis=0)
            translation = np.array([0.0, 0.0, focal * np.ptp((skin - centre) @ rotation.T, axis=0)[1] / max(bottom - top, 1)]) - rotation @ centre
            for _ in range(3):
                # Move and scale the projected head onto the subject's bounding box.
                projected = project(skin, rotation, translation, focal, size)
                shown = np.array([*projected.min(axis=0), *projected.max(axis=0)])
                grow = (box[3] - box[1]) / max(shown[3] - shown[1], 1.0)
                camera_centre = rotation @ centre + translation
                shift = ((box[:2] + box[2:]) / 2.0 - (shown[:2] + shown[2:]) / 2.0) * camera_centre[2] / focal
                camera_centre = np.array([camera_centre[0] + shift[0], camera_centre[1] + shift[1], camera_centre[2]])
                camera_centre /= grow  # nearer or further, the image position kept
                translation = camera_centre - rotation @ centre
            trial = x.copy()
            trial[6 * number : 6 * number + 3] = axis_angle(rotation)
            trial[6 * number + 3 : 6 * number + 6] = translation * np.array([1.0, 1.0, self.focal0 / focal])
            free = np.arange(6 * number, 6 * number + 6)
            for _ in range(2):
                self.choose(trial)
                trial = self._least_squares(trial, free)
            cost = float(np.sum(self.residuals(trial) ** 2))
            if best is None or cost < best[0]:
                best = (cost, trial)
        return best[1]

    def failure(self, x: np.ndarray) -> str | None:
        """Why the fit ``x`` is implausible (None when it is not): see :data:`FAILED_LANDMARK_RMS`."""
        front = self.views[0]
        poses, focal, coefficients = self.unpack(x)
        rotation, translation = poses[0]
        error = project(self.marks.points(coefficients)[self.use], rotation, translation, focal, (front.width, front.height)) - front.landmarks
        rms = float(np.sqrt((error**2).sum(axis=1).mean()))
        if rms > FAILED_LANDMARK_RMS * front.height:
            return f"its landmarks miss by {rms:.1f} px RMS (at most {FAILED_LANDMARK_RMS * front.height:.1f} px on this photograph)"
        fov = PhotoCamera(rotation, translation, focal, front.width, front.height).fov
        if self.fit_focal and not PLAUSIBLE_FOV[0] <= fov <= PLAUSIBLE_FOV[1]:
            return f"its field of view came out {fov:.1f} degrees (a camera's: {PLAUSIBLE_FOV[0]:g}-{PLAUSIBLE_FOV[1]:g}; give --fov when known)"
        if coefficients.size and np.abs(coefficients).max() > MAX_COEFFICIENT:
            mode = int(np.argmax(np.abs(coefficients)))
            return f"identity coefficient {mode + 1} came out {coefficients[mode]:.1f}, beyond the model's range (±{MAX_COEFFICIENT:g})"
        return None

    def report(self, x: np.ndarray) -> dict[str, float]:
        """RMS residuals in pixels: the front landmarks and each view's outline."""
        self.choose(x)
        poses, focal, coefficients = self.unpack(x)
        report = {}
        for number, ((rotation, translation), view) in enumerate(zip(poses, self.views)):
            name = "front" if number == 0 else "profile"
            size = (view.width, view.height)
            if view.landmarks is not None:
                error = project(self.marks.points(coefficients)[self.use], rotation, translation, focal, size) - view.landmarks
                report[f"{name}_landmarks"] = float(np.sqrt((error**2).sum(axis=1).mean()))
            gaps = []
            for side, chosen in view.chosen.items():
                projected = self._crossings(chosen, coefficients, rotation, translation, focal, size)
                gaps.append(projected[:, 0] - view.outline.at(side, projected[:, 1]))
            if gaps and np.concatenate(gaps).size:
                report[f"{name}_outline"] = float(np.sqrt(np.nanmean(np.concatenate(gaps) ** 2)))
        return report
