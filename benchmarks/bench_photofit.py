"""A head from photographs: the ICT-FaceKit identity model fitted to Mitsuba renders of random ICT heads (front, and front + profile), per-vertex error against the true head vs the mean head's, and the fit time."""

from __future__ import annotations

import importlib.util
import statistics
from pathlib import Path

import numpy as np

from .harness import Row

ICT_DIR = Path(__file__).resolve().parent.parent.parent / "shared" / "assets" / "ict-facekit" / "FaceXModel"
HEADS = 6
SEED = 7
#: The heads are turned by up to this much (yaw, pitch, roll degrees) before they are photographed.
JITTER = (10.0, 6.0, 3.0)


def random_heads(identity, count: int, seed: int = SEED) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """(coefficients, 3×3 turn, profile side ±90°) of ``count`` heads: c ~ N(0, 1) clipped to ±2 (the model's own prior)."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    heads = []
    for number in range(count):
        coefficients = np.clip(rng.normal(0.0, 1.0, identity.size), -2.0, 2.0)
        angles = [rng.uniform(-limit, limit) for limit in JITTER]
        turn = Rotation.from_euler("yxz", angles, degrees=True).as_matrix()
        heads.append((coefficients, turn, 90.0 if number % 2 else -90.0))
    return heads


def rms_mm(points: np.ndarray, truth: np.ndarray, count: int) -> float:
    """Per-vertex RMS distance (mm) over the first ``count`` OBJ vertices (the model is in cm)."""
    return 10.0 * float(np.sqrt(((points[:count] - truth[:count]) ** 2).sum(axis=1).mean()))


def run(quick: bool) -> list[Row]:
    if not (ICT_DIR / "generic_neutral_mesh.obj").is_file():
        return [Row("photofit", "skipped", note=f"ICT-FaceKit asset not present at {ICT_DIR}")]
    if importlib.util.find_spec("dlib") is None or importlib.util.find_spec("face_recognition_models") is None:
        return [Row("photofit", "skipped", note="needs the [detect] extra (dlib-bin, face-recognition-models)")]
    from usdface.face.photofit import fit_photo
    from usdface.face.photofit_camera import turn_y
    from usdface.face.photofit_identity import FACE_VERTICES, SKIN_VERTICES, identity_model
    from usdface.render.photofit_embedding import HeadRenderer, landmark_model

    identity = identity_model(ICT_DIR)
    landmark_model(identity)  # embedded once (cached), not timed with the fits
    renderer = HeadRenderer(ICT_DIR)
    photos = []
    for coefficients, turn, side in random_heads(identity, 2 if quick else HEADS):
        truth = identity.head(coefficients)
        photos.append((truth, renderer.render(truth, turn), renderer.render(truth, turn @ turn_y(side))))
    rows = []
    for label, with_profile in (("front", False), ("front + profile", True)):
        fit_face, fit_head, mean_face, mean_head, seconds, per_head = [], [], [], [], [], []
        for truth, front, profile in photos:
            result = fit_photo(front, profile if with_profile else None, ict_dir=ICT_DIR, landmark_model=landmark_model)
            fit_face.append(rms_mm(result.points, truth, FACE_VERTICES))
            fit_head.append(rms_mm(result.points, truth, SKIN_VERTICES))
            mean_face.append(rms_mm(identity.neutral, truth, FACE_VERTICES))
            mean_head.append(rms_mm(identity.neutral, truth, SKIN_VERTICES))
            seconds.append(result.seconds)
            per_head.append(f"{fit_face[-1]:.2f}/{mean_face[-1]:.2f}")
        face, face_mean = float(np.mean(fit_face)), float(np.mean(mean_face))
        head, head_mean = float(np.mean(fit_head)), float(np.mean(mean_head))
        rows.append(Row(
            "photofit",
            f"ICT identity model fitted to {len(photos)} random ICT heads, {label}, 512 px renders (review look, 8 spp, turned up to 10°)",
            metrics={"face_rms_mm": face, "mean_head_face_rms_mm": face_mean, "head_rms_mm": head, "mean_head_head_rms_mm": head_mean,
                     "fit_s_median": statistics.median(seconds)},
            ratios={"face_vs_mean_head": face / face_mean, "head_vs_mean_head": head / head_mean},
            note=f"mean of per-head RMS; mean head = the generic neutral (c = 0); per head face fit/mean mm: {', '.join(per_head)}; goal ratio <= 0.5",
        ))
    return rows
