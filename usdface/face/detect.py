"""dlib's 68 iBUG / Multi-PIE landmarks found in an image (a photograph or a render).

:func:`detect_68` uses dlib's frontal face detector and its 68-point shape
predictor (the model file ships in the ``face-recognition-models`` package;
nothing is downloaded); :func:`detect_or_fail` smooths the image first and
tries harder before it gives up. Rendering heads to find their landmarks is
:mod:`usdface.render.landmarks`'s. dlib is imported when first used.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ConfigurationError, FaceModelError

#: Gaussian blur (pixels per 512 of image height) before detection: render noise or sensor noise
#: moves dlib's points by about 2.7 px RMS on a 512-pixel image at 8 samples per pixel, 0.8 px once blurred.
DETECT_BLUR = 1.0


@dataclass(frozen=True)
class Detection:
    """68 landmarks in an image: (68, 2) pixel positions (x right, y down) and the face detector's score."""

    points: np.ndarray
    score: float


@functools.cache
def dlib_models() -> tuple[Any, Any]:
    """dlib's face detector and 68-point shape predictor; a :class:`ConfigurationError` naming the packages when missing."""
    try:
        import dlib
        import face_recognition_models
    except ImportError as exc:
        raise ConfigurationError(
            "automatic landmarks need dlib and its 68-point model: install the dlib-bin and face-recognition-models packages"
        ) from exc
    return dlib.get_frontal_face_detector(), dlib.shape_predictor(face_recognition_models.pose_predictor_model_location())


def detect_68(image: np.ndarray, upsample: int = 1) -> Detection | None:
    """The most confident face's 68 landmarks in an 8-bit RGB (or grey) image, or None when no face is found."""
    detector, predictor = dlib_models()
    pixels = np.ascontiguousarray(image, dtype=np.uint8)
    boxes, scores, _ = detector.run(pixels, upsample, 0.0)
    if not boxes:
        return None
    best = int(np.argmax(scores))
    shape = predictor(pixels, boxes[best])
    points = np.array([[shape.part(k).x, shape.part(k).y] for k in range(shape.num_parts)], dtype=np.float64)
    return Detection(points, float(scores[best]))


def smoothed(image: np.ndarray) -> np.ndarray:
    """The image blurred by :data:`DETECT_BLUR` pixels per 512 of its height (steadies the shape predictor)."""
    from scipy.ndimage import gaussian_filter

    sigma = DETECT_BLUR * image.shape[0] / 512.0
    return np.clip(np.rint(gaussian_filter(image.astype(np.float32), (sigma, sigma, 0.0))), 0, 255).astype(np.uint8)


def detect_or_fail(image: np.ndarray, what: str) -> np.ndarray:
    """dlib's 68 points (pixel indices) on ``image``, smoothed first and upsampled if need be; a clear error when there is no face."""
    image = smoothed(image)
    found = detect_68(image)
    if found is None:
        found = detect_68(image, upsample=2)
    if found is None:
        raise FaceModelError(f"no face found in {what}")
    return found.points
