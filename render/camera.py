"""Cameras: presets framed from the head's bounds, or a UsdGeom.Camera from the stage.

Presets: ``front`` (the whole head, straight on), ``three-quarter`` (turned
35 degrees towards the viewer's left) and ``mouth`` (a close-up, straight
on, of the lips and jaw, which fill :data:`MOUTH_FILL` of the frame's
width; the contact sheet's default). A ``UsdGeom.Camera`` authored in the
stage takes precedence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import numpy as np
from pxr import Gf, Usd, UsdGeom

from usdface.errors import RenderSettingsError

from .geometry import HeadFrame

PRESETS = ("front", "three-quarter", "mouth")
PRESET_FOV = 24.0  # vertical degrees: a long portrait lens (about 85 mm on full frame)
THREE_QUARTER_TURN = 35.0
FRAME_MARGIN = 1.12
#: Share of the frame's width the lips and jaw fill in the ``mouth`` close-up.
MOUTH_FILL = 0.6


@dataclass(frozen=True)
class CameraView:
    """Where a camera is and what it sees (``fov`` in degrees along ``fov_axis``)."""

    name: str
    origin: tuple[float, float, float]
    target: tuple[float, float, float]
    up: tuple[float, float, float]
    fov: float
    fov_axis: str = "y"
    near: float = 0.01
    far: float = 10000.0

    def sensor_dict(self, mi: ModuleType, width: int, height: int, spp: int) -> dict[str, Any]:
        """A Mitsuba perspective sensor with an RGBA film and a box pixel filter.

        The box filter keeps samples uncorrelated across pixels, which the
        denoiser needs, and gives exact per-pixel values in the ID pass.
        """
        return {
            "type": "perspective",
            "fov": self.fov,
            "fov_axis": self.fov_axis,
            "near_clip": self.near,
            "far_clip": self.far,
            "to_world": mi.ScalarTransform4f().look_at(origin=list(self.origin), target=list(self.target), up=list(self.up)),
            "film": {
                "type": "hdrfilm",
                "width": width,
                "height": height,
                "pixel_format": "rgba",
                "rfilter": {"type": "box"},
            },
            "sampler": {"type": "independent", "sample_count": spp},
        }


def preset_view(name: str, head: HeadFrame, aspect: float) -> CameraView:
    """The preset camera ``name`` framing ``head`` for an image of ``aspect`` (width / height)."""
    if name not in PRESETS:
        raise RenderSettingsError(f"unknown camera {name!r}; presets: {', '.join(PRESETS)}")
    up = np.asarray(head.up)
    front = np.asarray(head.front)
    right = head.right
    bounds = head.bounds
    height = head.extent(up)
    width = head.extent(right)
    depth = head.extent(front)
    half_fov = math.radians(PRESET_FOV) / 2.0
    if name == "mouth":
        target = np.asarray(head.mouth)
        # The jaw's width is measured at the target's depth: no margin, no depth.
        fit_height = head.jaw_width / MOUTH_FILL / aspect / 2.0
        distance = fit_height / math.tan(half_fov)
        direction = front
    else:
        target = bounds.center
        turn = math.radians(-THREE_QUARTER_TURN if name == "three-quarter" else 0.0)
        direction = math.cos(turn) * front + math.sin(turn) * right
        fit_height = max(height, width / aspect) * FRAME_MARGIN / 2.0
        distance = fit_height / math.tan(half_fov) + depth / 2.0
    origin = target + direction * distance
    return CameraView(
        name, tuple(origin.tolist()), tuple(np.asarray(target).tolist()), tuple(up.tolist()), PRESET_FOV, "y",
        near=max(distance * 0.01, 1e-3), far=distance * 20.0,
    )


def stage_camera(stage: Usd.Stage, time: float) -> CameraView | None:
    """The first ``UsdGeom.Camera`` in the stage as a view, or None when there is none.

    The camera's horizontal aperture and focal length give the horizontal
    field of view; its clipping range is kept.
    """
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.Camera):
            return _view_of(UsdGeom.Camera(prim), time)
    return None


def _view_of(camera: UsdGeom.Camera, time: float) -> CameraView:
    gf_camera = camera.GetCamera(Usd.TimeCode(time))
    matrix = gf_camera.transform
    origin = matrix.Transform(Gf.Vec3d(0, 0, 0))
    forward = matrix.TransformDir(Gf.Vec3d(0, 0, -1)).GetNormalized()
    up = matrix.TransformDir(Gf.Vec3d(0, 1, 0)).GetNormalized()
    fov = gf_camera.GetFieldOfView(Gf.Camera.FOVHorizontal)
    if not 0 < fov < 180:
        raise RenderSettingsError(f"camera {camera.GetPath()} has an unusable field of view ({fov:.3g} degrees)")
    near, far = gf_camera.clippingRange.min, gf_camera.clippingRange.max
    return CameraView(
        str(camera.GetPath()),
        tuple(origin),
        tuple(origin + forward),
        tuple(up),
        float(fov),
        "x",
        near=float(max(near, 1e-4)),
        far=float(far),
    )
