"""Where the head is: bounds and the frame cameras and lights are placed in."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from usdface.errors import FaceModelError


@dataclass(frozen=True)
class Bounds:
    """An axis-aligned box."""

    low: tuple[float, float, float]
    high: tuple[float, float, float]

    @classmethod
    def of(cls, point_sets: Iterable[np.ndarray]) -> Bounds:
        """The box around every point of every array (each (n, 3))."""
        arrays = [np.asarray(points, dtype=np.float64).reshape(-1, 3) for points in point_sets]
        arrays = [a for a in arrays if a.size]
        if not arrays:
            raise FaceModelError("no points to frame")
        stacked = np.concatenate(arrays)
        if not np.all(np.isfinite(stacked)):
            raise FaceModelError("points hold NaN or infinite values")
        return cls(tuple(stacked.min(axis=0).tolist()), tuple(stacked.max(axis=0).tolist()))

    @property
    def center(self) -> np.ndarray:
        return (np.asarray(self.low) + np.asarray(self.high)) / 2.0

    @property
    def size(self) -> np.ndarray:
        return np.asarray(self.high) - np.asarray(self.low)

    @property
    def radius(self) -> float:
        """Half the box's diagonal."""
        return float(np.linalg.norm(self.size) / 2.0)


@dataclass(frozen=True)
class HeadFrame:
    """Where the head is and which way it faces: the frame cameras and lights are placed in."""

    bounds: Bounds
    up: tuple[float, float, float]
    front: tuple[float, float, float]
    mouth: tuple[float, float, float]
    jaw_width: float  # the head's width across the front of the lower face (lips and jaw)

    @property
    def right(self) -> np.ndarray:
        """The viewer's right when looking at the face from the front."""
        return np.cross(np.asarray(self.up), np.asarray(self.front))

    def extent(self, axis: np.ndarray) -> float:
        """The box's size along a unit ``axis`` (a world axis up to sign)."""
        return float(abs(np.dot(self.bounds.size, np.abs(axis))))


def head_frame(parts: dict[str, list[np.ndarray]], up_axis: str = "Y") -> HeadFrame:
    """The head's frame from its parts' points (``{part token: [points, ...]}``).

    The face looks along +Z for a Y-up stage and along -Y for a Z-up one
    (the USD and ICT-FaceKit conventions). The head's bounds come from the
    skin part when there is one, else from every part; the mouth is the
    centre of the mouth, teeth and tongue parts, else a point a quarter of
    the head's height below its centre on its front. The jaw width is the
    head's width, across its front half, in a band a tenth of its height
    around the mouth.
    """
    if up_axis not in ("Y", "Z"):
        raise FaceModelError(f"unsupported stage up axis {up_axis!r}")
    up = np.array([0.0, 1.0, 0.0]) if up_axis == "Y" else np.array([0.0, 0.0, 1.0])
    front = np.array([0.0, 0.0, 1.0]) if up_axis == "Y" else np.array([0.0, -1.0, 0.0])
    head_sets = parts.get("skin") or [points for sets in parts.values() for points in sets]
    bounds = Bounds.of(head_sets)
    mouth_sets = [points for name in ("mouth", "teeth", "tongue") for points in parts.get(name, [])]
    if mouth_sets:
        mouth_center = Bounds.of(mouth_sets).center
        # Aim at the lips, in front of the interior parts.
        front_most = float(np.dot(bounds.high, np.maximum(front, 0)) + np.dot(bounds.low, np.minimum(front, 0)))
        depth_to_front = front_most - float(np.dot(mouth_center, front))
        mouth = mouth_center + front * depth_to_front * 0.5
    else:
        height = float(np.dot(bounds.size, up))
        depth = float(abs(np.dot(bounds.size, front)))
        mouth = bounds.center - up * height * 0.25 + front * depth * 0.35
    return HeadFrame(bounds, tuple(up.tolist()), tuple(front.tolist()), tuple(np.asarray(mouth).tolist()), _jaw_width(head_sets, bounds, up, front, mouth))


def _jaw_width(point_sets: list[np.ndarray], bounds: Bounds, up: np.ndarray, front: np.ndarray, mouth: np.ndarray) -> float:
    points = np.concatenate([np.asarray(points, dtype=np.float64).reshape(-1, 3) for points in point_sets])
    height = float(abs(np.dot(bounds.size, up)))
    band = np.abs((points - mouth) @ up) < 0.05 * height
    band &= (points - bounds.center) @ front > 0
    right = np.cross(up, front)
    across = points[band] @ right if band.any() else points @ right
    return float(across.max() - across.min())
