"""Rendering one shot frame by frame: evaluate the face, update the scene, render, denoise, write the EXR.

A :class:`RenderJob` says everything about a render in plain, picklable
values, so any worker (a local thread, a Dask worker process) can build its
own :class:`FrameRenderer` from it: the stage is opened and the scene built
once per renderer, then each frame only moves vertices.
"""

from __future__ import annotations

import logging
import time
from concurrent.futures import Future
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from usdface import __version__, mitsuba_setup
from usdface.errors import RenderSettingsError
from usdface.usd.layers import open_stage

from .camera import PRESETS, preset_view, stage_camera
from .denoise import denoise, denoiser_available
from .exr import Channel, ExrWriter, smpte_timecode
from .frames import frame_file
from .lights import load_rig, rig_emitters, stage_emitters
from .looks import load_look
from .movie import frame_rate
from .scene import PART_IDS, FaceScene, FramePasses, SceneSettings
from .shot import ShotFace, read_shot

log = logging.getLogger(__name__)

BASE_CHANNELS = ("R", "G", "B", "A", "albedo.R", "albedo.G", "albedo.B", "N.X", "N.Y", "N.Z", "Z", "ID")
DENOISED_CHANNELS = ("denoised.R", "denoised.G", "denoised.B")


@dataclass(frozen=True)
class RenderJob:
    """Everything a worker needs to render frames of one shot (plain, hashable values)."""

    shot_path: str
    out_dir: str
    name: str
    width: int = 1920
    height: int = 1080
    spp: int = 64
    aov_spp: int = 4
    max_depth: int = 8
    camera: str = "front"
    variant: str | None = None
    denoise: bool = True
    look: str = "default"
    rig: str = "studio"

    def __post_init__(self) -> None:
        if self.camera not in PRESETS:
            raise RenderSettingsError(f"unknown camera {self.camera!r}; presets: {', '.join(PRESETS)}")
        SceneSettings(self.width, self.height, self.spp, self.aov_spp, self.max_depth)

    def exr_path(self, frame: int) -> Path:
        """Where ``frame``'s EXR goes."""
        return frame_file(self.out_dir, self.name, frame)

    def required_channels(self) -> tuple[str, ...]:
        """The channels a finished frame of this job has (what resume checks for)."""
        return BASE_CHANNELS + (DENOISED_CHANNELS if self.denoise and denoiser_available() else ())


@dataclass(frozen=True)
class FrameTimings:
    """Seconds spent on one frame, by stage."""

    evaluate: float
    update: float
    render: float
    denoise: float
    submit: float


class FrameRenderer:
    """Renders frames of one job; builds its scene once (not thread-safe: one per thread)."""

    def __init__(self, job: RenderJob) -> None:
        self.job = job
        self.mi = mitsuba_setup.load(job.variant)
        stage = open_stage(job.shot_path)
        self.info = read_shot(stage, job.shot_path)
        self.face = ShotFace(stage)
        head = self.face.head(self.info.up_axis)
        self.view = stage_camera(stage, self.info.first_frame) or preset_view(job.camera, head, job.width / job.height)
        stage_lights = stage_emitters(stage, self.info.first_frame, self.mi)
        self.rig = load_rig(job.rig)
        emitters = stage_lights if stage_lights is not None else rig_emitters(self.rig, head, self.mi)
        self.lighting = "stage UsdLux lights" if stage_lights is not None else f"rig {self.rig.name}"
        settings = SceneSettings(job.width, job.height, job.spp, job.aov_spp, job.max_depth)
        self.scene = FaceScene(self.mi, self.face.meshes, load_look(job.look), self.view, emitters, settings)
        self.denoising = job.denoise and denoiser_available()
        self.writer = ExrWriter()
        self.last_timings: FrameTimings | None = None
        log.info(
            "scene of %s built: %d meshes, camera %s, %s, variant %s",
            job.shot_path, len(self.face.meshes), self.view.name, self.lighting, self.mi.variant(),
        )

    def render(self, frame: int) -> Future[Path]:
        """Render ``frame`` and queue its EXR; the future resolves once the file is on disk."""
        start = time.perf_counter()
        points = self.face.points(frame)
        evaluated = time.perf_counter()
        self.scene.set_points(points)
        updated = time.perf_counter()
        passes = self.scene.render(seed=frame)
        rendered = time.perf_counter()
        denoised = denoise(passes.beauty[..., :3], passes.albedo, passes.normal) if self.denoising else None
        denoise_done = time.perf_counter()
        future = self.writer.submit(self.job.exr_path(frame), frame_channels(passes, denoised), self.attributes(frame))
        self.last_timings = FrameTimings(
            evaluated - start, updated - evaluated, rendered - updated, denoise_done - rendered, time.perf_counter() - denoise_done
        )
        return future

    def attributes(self, frame: int) -> dict[str, Any]:
        """The EXR header of ``frame``."""
        rate = frame_rate(self.info.fps)
        return {
            "frame": int(frame),
            "usdface:timeCode": float(frame),
            "FramesPerSecond": (rate.numerator, rate.denominator),
            "smpte:TimeCode": smpte_timecode(frame, self.info.fps),
            "usdface:shot": str(self.job.shot_path),
            "usdface:faceAsset": self.info.face_asset,
            "usdface:visemes": ",".join(self.info.visemes_at(frame)) or "sil",
            "usdface:camera": self.view.name,
            "usdface:lighting": self.lighting,
            "usdface:renderer": f"Mitsuba {self.mi.__version__} {self.mi.variant()}, {self.job.spp} spp, path max_depth {self.job.max_depth}",
            "usdface:partIds": ",".join(f"{value}={part}" for part, value in PART_IDS.items()),
            "usdface:denoised": int(self.denoising),
            "Software": f"usdface {__version__}",
        }

    def close(self) -> None:
        """Wait for queued EXR writes."""
        self.writer.close()


def frame_channels(passes: FramePasses, denoised: np.ndarray | None) -> list[Channel]:
    """The EXR channels of a frame: half RGBA (noisy beauty), denoised RGB, albedo, normal; float Z and ID."""
    channels = [Channel(name, "half", passes.beauty[..., i]) for i, name in enumerate("RGBA")]
    if denoised is not None:
        channels += [Channel(name, "half", denoised[..., i]) for i, name in enumerate(DENOISED_CHANNELS)]
    channels += [Channel(f"albedo.{c}", "half", passes.albedo[..., i]) for i, c in enumerate("RGB")]
    channels += [Channel(f"N.{c}", "half", passes.normal[..., i]) for i, c in enumerate("XYZ")]
    channels += [Channel("Z", "float", passes.depth[..., 0]), Channel("ID", "float", passes.part_id[..., 0])]
    return channels
