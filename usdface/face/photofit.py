"""A head from photographs (a PhotoFit analogue): the ICT-FaceKit identity model fitted to detected landmarks.

:func:`fit_photo` takes a front photograph (and optionally a profile) and
returns a :class:`FitResult`: the fitted head as a face model with the 53
ARKit expression shapes carried over by eq. 7.3, the estimated camera of
each photograph, the landmark residuals and the time taken.

- **Identity model** (:mod:`usdface.face.photofit_identity`).
  ICT-FaceKit's ten identity heads are its first ten PCA modes about the
  generic neutral (the differences identity_k − neutral are orthogonal):
  head(c) = neutral + Σ c_k (identity_k − neutral), the neutral being the
  model's mean head. The coefficients have a unit Gaussian prior (identity
  k is c_k = 1).
- **Landmark model.** dlib's 68 points are not fixed vertices: the
  detector sees an eye corner or the mouth's outline where the rendered
  face shows it, and that place slides over the mesh as the head changes.
  So the landmarks are embedded the way the detector sees them: the mean
  head and a head along each identity mode are rendered from the front
  with the review look, the detector is run on each, and each landmark's
  camera ray is cast onto that head. The landmarks' 3D positions are then
  linear in c: L(c) = L_0 + Σ c_k J_k. The embedding renders, so it is
  given to :func:`fit_photo` (``landmark_model``:
  :func:`usdface.render.photofit_embedding.landmark_model`, cached in the
  user cache folder). Only the inner points (brows, eyes, nose, mouth:
  iBUG 17-67) are used; the jaw contour (0-16) is a silhouette that slides
  with pose as well.
- **Outlines** (:mod:`usdface.face.photofit_outline`). The subject's
  outline (pixels unlike the background, read from the image border; edges
  placed to a fraction of a pixel by the edge pixels' coverage) is
  matched, row by row, to the outline of the current head: per row the
  projected skin edge furthest left or right that crosses it
  (correspondences re-found each round, so they slide over the mesh). On
  the front photograph from the top of the head (or the brows,
  ``outline="face"``) down to the chin; on a profile from the top of the
  head down to the chin, both sides (the face's profile and the back of
  the head).
- **Camera and fit** (:mod:`usdface.face.photofit_solve`). A pinhole
  camera per photograph (rotation, translation; one focal length,
  principal point at the image centre) and c are solved jointly by
  regularised non-linear least squares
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

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..errors import FaceModelError
from .detect import detect_or_fail, dlib_models
from .model import FaceModel
from .photofit_camera import PhotoCamera
from .photofit_identity import IdentityModel, LandmarkModel, find_ict_dir, identity_model
from .photofit_landmarks import MULTI_PIE
from .photofit_outline import Outline, front_outline_problem, profile_outline_problem, stands_out
from .photofit_photo import as_image
from .photofit_solve import Fitter, View

#: The models :func:`fit_photo` can fit.
MODELS = ("ict",)
#: iBUG 68 numbers of the inner landmarks (brows, nose, eyes, mouth) used on a front photograph.
INNER = tuple(range(17, 68))
#: Prior weight on the identity coefficients (their prior standard deviation is 1): front only, and with a profile.
PRIOR_WEIGHT = 1.0
PRIOR_WEIGHT_PROFILE = 0.3
#: ``outline`` choices: the landmarks whose rows the front outline is matched from, down to the chin (empty: the top of the head).
OUTLINES: dict[str, tuple[int, ...]] = {"head": (), "face": (19, 24), "none": ()}
#: The landmark the matched outline rows end at.
OUTLINE_BOTTOM = (MULTI_PIE["chin"],)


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
    *,
    landmark_model: Callable[[IdentityModel], LandmarkModel],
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
    :func:`usdface.face.import_ict`. ``landmark_model`` gives the landmarks
    as the detector sees them on the identity model
    (:func:`usdface.render.photofit_embedding.landmark_model`).
    """
    started = time.perf_counter()
    if model not in MODELS:
        raise FaceModelError(f"model must be one of {', '.join(MODELS)}, got {model!r}")
    if outline not in OUTLINES:
        raise FaceModelError(f"outline must be one of {', '.join(OUTLINES)}, got {outline!r}")
    if fov is not None and not 1.0 <= fov <= 150.0:
        raise FaceModelError(f"the field of view must be 1-150 degrees, got {fov}")
    if prior_weight is None:
        prior_weight = PRIOR_WEIGHT if profile is None else PRIOR_WEIGHT_PROFILE
    front_image = as_image(front)
    profile_image = as_image(profile) if profile is not None else None
    if profile_image is not None and not stands_out(profile_image):
        raise FaceModelError("no head found in the profile photograph (nothing stands out from its background)")
    directory = find_ict_dir(ict_dir)
    dlib_models()  # a clear error now when the detector is not installed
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
    views = [View(width, height, front_outline, ("left", "right"), (OUTLINES[outline], OUTLINE_BOTTOM))]
    if profile_image is not None:
        profile_outline = Outline.of(profile_image)
        problem = profile_outline_problem(profile_outline, profile_image.shape[1])
        if problem is None:
            views.append(View(profile_image.shape[1], profile_image.shape[0], profile_outline, ("left", "right"), ((), OUTLINE_BOTTOM)))
        else:
            notes.append(f"the profile photograph was not used: its subject {problem}")
    fitter = Fitter(identity, marks, use, pixels[use], height, count, fov, prior_weight)
    solution = fitter.solve(views)
    failure = fitter.failure(solution, views)
    if failure is not None and (len(views) > 1 or front_outline is not None):
        # The outlines pulled the head away from the landmarks: fit the front landmarks alone.
        notes.append(f"fitted to the front landmarks alone: with the outlines {failure}")
        views = [View(width, height, None, ("left", "right"), (OUTLINES["none"], OUTLINE_BOTTOM))]
        solution = fitter.solve(views)
        failure = fitter.failure(solution, views)
    if failure is not None:
        raise FaceModelError(f"cannot fit a head to the front photograph: {failure}; is it a frontal photograph of one face?")
    coefficients = fitter.coefficients(solution, views)
    cameras = tuple(fitter.cameras(solution, views))
    residuals_px = fitter.report(solution, views)
    full = np.zeros(identity.size)
    full[:count] = coefficients
    head = identity.head(full)
    from .ict import import_ict

    face = import_ict(directory, pca=full.tolist(), visemes=visemes)
    face = face.with_changes(name="photofit", metadata={**face.metadata, "photofit": "fitted to photographs",
                                                        "photofitFovDegrees": f"{cameras[0].fov:.3g}"})
    return FitResult(face, full, cameras, residuals_px, time.perf_counter() - started, head, tuple(notes))
