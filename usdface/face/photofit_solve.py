"""The PhotoFit solve: cameras and identity coefficients by regularised non-linear least squares.

Parameters x: per view a rotation (axis-angle, 3) and translation (3), then
the log focal length (1, shared), then the identity coefficients c. The
objective (:meth:`Fitter.residuals`) is a function of x, the views and the
outline correspondences alone; :meth:`Fitter.choose` returns those
correspondences for a given x and nothing is stored between calls.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from .photofit_camera import PhotoCamera, axis_angle, orthographic_start, project, rodrigues, turn_y
from .photofit_identity import SKIN_VERTICES, IdentityModel, LandmarkModel
from .photofit_outline import Outline, outline_crossings
from .topology import unique_edges

#: Landmark residual scale: pixels per unit of the image's height (a 512-pixel photo: about 2.6 px).
LANDMARK_SIGMA = 0.005
#: Field of view (vertical degrees) the fit starts from when none is given, and the spread of its prior (log).
FOV_GUESS = 30.0
FOV_LOG_SPREAD = 0.5
#: Outline correspondences: one per band of this share of the image height, re-found this many times.
SILHOUETTE_STEP = 0.006
SILHOUETTE_ROUNDS = 4
#: Weight of an outline residual against a landmark's (outlines are steadier than dlib's points: 0.3-0.5 px RMS on renders).
SILHOUETTE_WEIGHT = 5.0
#: A fit has failed when its landmarks miss by more than this RMS (a share of the front photograph's height: 10 px at
#: 512, four times dlib's jitter), its estimated field of view lies outside these degrees, or an identity
#: coefficient lies further than this from the mean head (the prior's standard deviation is 1).
FAILED_LANDMARK_RMS = 0.02
PLAUSIBLE_FOV = (8.0, 75.0)
MAX_COEFFICIENT = 4.0

#: Per view, per outline side matched, the (edges, weights) of the head's outline crossings (:func:`outline_crossings`).
Crossings = tuple[Mapping[str, tuple[np.ndarray, np.ndarray]], ...]
Pose = tuple[np.ndarray, np.ndarray]


@dataclass(frozen=True)
class View:
    """One photograph in the fit: its size, the outline matched (None: none) and which of it."""

    width: int
    height: int
    outline: Outline | None
    sides: tuple[str, ...]  # outline sides matched ("left", "right")
    row_marks: tuple[tuple[int, ...], tuple[int, ...]]  # landmark numbers bounding the matched rows (top: none = the top of the head; bottom)

    @property
    def size(self) -> tuple[int, int]:
        return self.width, self.height


def default_focal(height: int, fov: float | None) -> float:
    """The focal length (pixels) of a vertical field of view (default :data:`FOV_GUESS`) on an image ``height`` high."""
    return height / 2.0 / np.tan(np.radians(fov if fov is not None else FOV_GUESS) / 2.0)


class Fitter:
    """The joint least-squares problem: per view a camera (rotation, translation), one focal length, c.

    The first view is the front photograph, whose ``landmarks`` ((k, 2)
    pixels of the landmark numbers ``use``) are fitted; ``height`` is its
    height in pixels. ``count`` identity modes are fitted; ``fov`` fixes
    the field of view (None: estimated).
    """

    def __init__(self, identity: IdentityModel, marks: LandmarkModel, use: np.ndarray, landmarks: np.ndarray, height: int,
                 count: int, fov: float | None, prior_weight: float) -> None:
        self.marks = marks
        self.use = use
        self.landmarks = landmarks
        self.count = count
        self.fit_focal = fov is None
        self.prior_weight = prior_weight
        self.focal0 = default_focal(height, fov)
        self.scale = LANDMARK_SIGMA * height
        self.skin_modes = identity.modes[:count, :SKIN_VERTICES]
        self.skin_neutral = identity.neutral[:SKIN_VERTICES]
        self.edges = unique_edges(identity.triangles)

    def unpack(self, x: np.ndarray, views: Sequence[View]) -> tuple[list[Pose], float, np.ndarray]:
        """Per view (rotation, translation), the focal length and c."""
        poses = []
        for number in range(len(views)):
            block = x[6 * number : 6 * number + 6]
            poses.append((rodrigues(block[:3]), block[3:6]))
        offset = 6 * len(views)
        focal = self.focal0 * float(np.exp(x[offset])) if self.fit_focal else self.focal0
        # The focal length and the distance move together (the face's size in the image stays).
        poses = [(rotation, translation * np.array([1.0, 1.0, focal / self.focal0])) for rotation, translation in poses]
        return poses, focal, x[offset + 1 : offset + 1 + self.count]

    def coefficients(self, x: np.ndarray, views: Sequence[View]) -> np.ndarray:
        return self.unpack(x, views)[2]

    def cameras(self, x: np.ndarray, views: Sequence[View]) -> list[PhotoCamera]:
        poses, focal, _ = self.unpack(x, views)
        return [PhotoCamera(rotation, translation, focal, view.width, view.height) for (rotation, translation), view in zip(poses, views)]

    def skin(self, coefficients: np.ndarray, vertices: np.ndarray | None = None) -> np.ndarray:
        """The skin's points at c (only ``vertices`` when given)."""
        if vertices is None:
            return self.skin_neutral + np.tensordot(coefficients, self.skin_modes, axes=1)
        return self.skin_neutral[vertices] + np.tensordot(coefficients, self.skin_modes[:, vertices], axes=1)

    def _landmark_error(self, coefficients: np.ndarray, pose: Pose, focal: float, size: tuple[int, int]) -> np.ndarray:
        """(k, 2) pixels from the front photograph's landmarks to the model's, projected."""
        rotation, translation = pose
        return project(self.marks.points(coefficients)[self.use], rotation, translation, focal, size) - self.landmarks

    def _crossings(self, chosen: tuple[np.ndarray, np.ndarray], coefficients: np.ndarray, pose: Pose, focal: float,
                   size: tuple[int, int]) -> np.ndarray:
        """(k, 2) pixel positions of the chosen outline crossings on the head at c."""
        edges, weights = chosen
        ends = project(self.skin(coefficients, edges.reshape(-1)), *pose, focal, size).reshape(-1, 2, 2)
        return (1.0 - weights)[:, None] * ends[:, 0] + weights[:, None] * ends[:, 1]

    def choose(self, x: np.ndarray, views: Sequence[View]) -> Crossings:
        """Per view, side and row, the skin edge on the outline of the head at ``x`` (:func:`outline_crossings`)."""
        poses, focal, coefficients = self.unpack(x, views)
        skin = self.skin(coefficients)
        all_marks = self.marks.points(coefficients)
        crossings = []
        for (rotation, translation), view in zip(poses, views):
            chosen: dict[str, tuple[np.ndarray, np.ndarray]] = {}
            crossings.append(chosen)
            if view.outline is None:
                continue
            size = view.size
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
                chosen[side] = (edges[good], weights[good])
        return tuple(crossings)

    def residuals(self, x: np.ndarray, views: Sequence[View], crossings: Crossings) -> np.ndarray:
        """The weighted residuals: the front landmarks, each view's outline at ``crossings``, the priors on c and the focal length."""
        poses, focal, coefficients = self.unpack(x, views)
        parts = []
        for number, (pose, view) in enumerate(zip(poses, views)):
            if number == 0:
                parts.append((self._landmark_error(coefficients, pose, focal, view.size) / self.scale).reshape(-1))
            if view.outline is None:
                continue
            for side, chosen in crossings[number].items():
                projected = self._crossings(chosen, coefficients, pose, focal, view.size)
                observed = view.outline.at(side, projected[:, 1])
                parts.append(SILHOUETTE_WEIGHT * np.nan_to_num(projected[:, 0] - observed) / self.scale)
        parts.append(np.sqrt(self.prior_weight) * coefficients)
        if self.fit_focal:
            parts.append(np.array([x[6 * len(views)] / FOV_LOG_SPREAD]))
        return np.concatenate(parts)

    def _least_squares(self, x: np.ndarray, views: Sequence[View], crossings: Crossings, free: np.ndarray | None = None) -> np.ndarray:
        """``x`` moved to the least-squares optimum of :meth:`residuals` (only the parameters ``free`` when given)."""
        from scipy.optimize import least_squares

        if free is None:
            return least_squares(lambda y: self.residuals(y, views, crossings), x,
                                 loss="soft_l1", f_scale=2.0, x_scale="jac", max_nfev=50 * x.size).x

        def partial(y: np.ndarray) -> np.ndarray:
            full = x.copy()
            full[free] = y
            return self.residuals(full, views, crossings)

        result = x.copy()
        result[free] = least_squares(partial, x[free], loss="soft_l1", f_scale=2.0, x_scale="jac", max_nfev=50 * free.size).x
        return result

    def solve(self, views: Sequence[View]) -> np.ndarray:
        """Landmarks alone (front camera and c) from a scaled-orthographic start, then each profile's camera, then everything with the outlines."""
        front = views[0]
        rotation, translation = orthographic_start(self.marks.base[self.use], self.landmarks, self.focal0, front.size)
        x = np.concatenate([axis_angle(rotation), translation, np.zeros(6 * (len(views) - 1)), [0.0], np.zeros(self.count)])
        landmarks_only = np.concatenate([np.arange(6), np.arange(6 * len(views), x.size)])
        x[landmarks_only] = self._least_squares(x[landmarks_only], (replace(front, outline=None),), ({},))
        for number in range(1, len(views)):
            outline = views[number].outline
            if outline is not None:
                x = self._start_profile(x, views, number, outline)
        if any(view.outline is not None for view in views):
            for _ in range(SILHOUETTE_ROUNDS):
                x = self._least_squares(x, views, self.choose(x, views))
        return x

    def _start_profile(self, x: np.ndarray, views: Sequence[View], number: int, outline: Outline) -> np.ndarray:
        """The profile camera: the front camera turned 90° either way, scaled and moved onto the outline; the better side kept."""
        view = views[number]
        poses, focal, coefficients = self.unpack(x, views)
        front_rotation = poses[0][0]
        skin = self.skin(coefficients)
        top, bottom = outline.rows
        rows = np.arange(top, bottom)
        box = np.array([np.nanmin(outline.left[rows]), top, np.nanmax(outline.right[rows]), bottom], dtype=np.float64)
        trials = []
        for turn in (90.0, -90.0):
            rotation = front_rotation @ turn_y(turn)
            centre = skin.mean(axis=0)
            translation = np.array([0.0, 0.0, focal * np.ptp((skin - centre) @ rotation.T, axis=0)[1] / max(bottom - top, 1)]) - rotation @ centre
            for _ in range(3):
                # Move and scale the projected head onto the subject's bounding box.
                projected = project(skin, rotation, translation, focal, view.size)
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
                crossings = self.choose(trial, views)
                trial = self._least_squares(trial, views, crossings, free)
            trials.append((float(np.sum(self.residuals(trial, views, crossings) ** 2)), trial))
        return min(trials, key=lambda scored: scored[0])[1]

    def failure(self, x: np.ndarray, views: Sequence[View]) -> str | None:
        """Why the fit ``x`` is implausible (None when it is not): see :data:`FAILED_LANDMARK_RMS`."""
        front = views[0]
        poses, focal, coefficients = self.unpack(x, views)
        rotation, translation = poses[0]
        error = self._landmark_error(coefficients, poses[0], focal, front.size)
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

    def report(self, x: np.ndarray, views: Sequence[View]) -> dict[str, float]:
        """RMS residuals in pixels: the front landmarks and each view's outline."""
        crossings = self.choose(x, views)
        poses, focal, coefficients = self.unpack(x, views)
        report = {}
        for number, (pose, view) in enumerate(zip(poses, views)):
            name = "front" if number == 0 else "profile"
            if number == 0:
                error = self._landmark_error(coefficients, pose, focal, view.size)
                report[f"{name}_landmarks"] = float(np.sqrt((error**2).sum(axis=1).mean()))
            if view.outline is None:
                continue
            gaps = []
            for side, chosen in crossings[number].items():
                projected = self._crossings(chosen, coefficients, pose, focal, view.size)
                gaps.append(projected[:, 0] - view.outline.at(side, projected[:, 1]))
            if gaps and np.concatenate(gaps).size:
                report[f"{name}_outline"] = float(np.sqrt(np.nanmean(np.concatenate(gaps) ** 2)))
        return report
