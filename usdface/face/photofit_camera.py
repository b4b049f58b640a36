"""Pinhole cameras for PhotoFit: projection, axis-angle rotations and a scaled-orthographic first guess."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def project(points: np.ndarray, rotation: np.ndarray, translation: np.ndarray, focal: float, size: tuple[int, int]) -> np.ndarray:
    """(k, 2) pixel positions of (k, 3) model points seen by a pinhole camera (principal point at the image centre)."""
    camera = points @ rotation.T + translation
    depth = np.maximum(camera[:, 2:3], 1e-6)
    return focal * camera[:, :2] / depth + np.array([size[0] / 2.0, size[1] / 2.0])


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


def turn_y(degrees: float) -> np.ndarray:
    """The rotation by ``degrees`` about +Y (the head's vertical axis); +90 turns the face (+Z) to +X."""
    angle = np.radians(degrees)
    return np.array([[np.cos(angle), 0.0, np.sin(angle)], [0.0, 1.0, 0.0], [-np.sin(angle), 0.0, np.cos(angle)]])


def orthographic_start(model_points: np.ndarray, pixels: np.ndarray, focal: float, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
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
