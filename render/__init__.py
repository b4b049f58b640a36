"""Review renders of a shot with Mitsuba 3: EXR frames with AOVs, previews, a contact sheet, a movie.

``usdface.render(shot, out_dir, ...)`` (this module is callable, so
``import usdface.render; usdface.render(...)`` works) renders the shot's
frames to ``OUT/<shot>.####.exr``: half RGBA beauty, ``denoised.*`` when
denoising, ``albedo.*``, ``N.*``, float ``Z`` and a part ``ID`` mask, with
the frame's metadata in the header. Frames already on disk are skipped
unless ``force``; failed frames are retried and reported in the result.
"""

from __future__ import annotations

import logging
import os
import sys
import time
import types
from dataclasses import dataclass
from pathlib import Path

from usdface.errors import OutputError, RenderSettingsError
from usdface.fileio import remove_stale_temporaries
from usdface.usd.layers import open_stage

from .camera import PRESETS
from .contact_sheet import tile_label, write_contact_sheet
from .exr import is_complete_exr, read_exr
from .frames import frame_file, frames_to_render, parse_frames, shot_name
from .lights import load_rig
from .movie import write_movie
from .pipeline import RenderJob
from .preview import TRANSFORMS, draw_label, frame_preview, write_image
from .runner import FrameResult, run_frames
from .shot import ShotInfo, read_shot

log = logging.getLogger(__name__)

__all__ = ["RenderResult", "render", "PRESETS"]


@dataclass(frozen=True)
class RenderResult:
    """What a render produced."""

    out_dir: Path
    frames: tuple[int, ...]
    rendered: tuple[int, ...]
    skipped: tuple[int, ...]
    failures: tuple[FrameResult, ...]
    exrs: dict[int, Path]
    previews: dict[int, Path]
    contact_sheet: Path | None
    movie: Path | None
    seconds: float

    @property
    def ok(self) -> bool:
        """Whether every requested frame has its EXR."""
        return not self.failures


def render(
    shot_path: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    frames: str | list[int] = "all",
    resolution: tuple[int, int] = (1920, 1080),
    spp: int = 64,
    camera: str | None = None,
    variant: str | None = None,
    workers: int = 1,
    scheduler: str | None = None,
    movie: bool = False,
    contact_sheet: bool = False,
    denoise: bool = True,
    force: bool = False,
    previews: bool = False,
    look: str = "default",
    rig: str = "studio",
    retries: int = 1,
    progress: bool = False,
    transform: str = "aces",
    aov_spp: int = 4,
) -> RenderResult:
    """Render ``frames`` of the shot at ``shot_path`` into ``out_dir``.

    ``spp`` samples the beauty pass, ``aov_spp`` the albedo/normal/depth
    pass; ``variant`` forces a Mitsuba variant (default: the best usable one);
    ``scheduler`` is a Dask scheduler address (``tcp://host:8786``);
    ``camera`` is a preset (default: the ``mouth`` close-up when a contact
    sheet is asked for, else ``front``);
    ``movie``/``contact_sheet``/``previews`` add the review outputs, shown
    through ``transform`` (``aces``: OpenColorIO's ACES 2.0 SDR view, or
    plain ``srgb``); ``look`` and ``rig`` name a material look and light
    rig shipped under ``render/`` or give TOML files.
    """
    started = time.perf_counter()
    shot_path = Path(shot_path)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out} is a file, not an output folder")
    if len(resolution) != 2:
        raise RenderSettingsError(f"resolution is (width, height), got {resolution!r}")
    if transform not in TRANSFORMS:
        raise RenderSettingsError(f"unknown display transform {transform!r}; choose {' or '.join(TRANSFORMS)}")
    info = read_shot(open_stage(shot_path), shot_path)
    wanted = parse_frames(frames, info.first_frame, info.last_frame)
    job = RenderJob(
        shot_path=str(shot_path.resolve()),
        out_dir=str(out.resolve()),
        name=shot_name(shot_path),
        width=int(resolution[0]),
        height=int(resolution[1]),
        spp=int(spp),
        aov_spp=int(aov_spp),
        camera=camera or ("mouth" if contact_sheet else "front"),
        variant=variant,
        denoise=denoise,
        look=look,
        rig=rig,
    )
    required = job.required_channels()
    done = [frame for frame in wanted if not force and is_complete_exr(job.exr_path(frame), required)]
    todo = frames_to_render(wanted, done, force)
    if done:
        log.info("%d frame(s) already rendered; skipping them (force=True renders them again)", len(done))
    out.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(out)
    results = run_frames(job, todo, workers=workers, scheduler=scheduler, retries=retries, progress=progress)
    failures = tuple(result for result in results if not result.ok)
    failed = {result.frame for result in failures}
    exrs = {frame: job.exr_path(frame) for frame in wanted if frame not in failed}
    backdrop = load_rig(rig).backdrop
    preview_paths: dict[int, Path] = {}
    if previews:
        for frame, path in exrs.items():
            image = frame_preview(read_exr(path), backdrop, transform)
            preview_paths[frame] = write_image(frame_file(out / "preview", job.name, frame, ".png"), image)
    sheet = None
    if contact_sheet and exrs:
        sheet = write_contact_sheet(exrs, out / f"{job.name}.contact_sheet.png", backdrop, transform=transform)
    film = None
    if movie and exrs:
        film = _write_movie(exrs, out / f"{job.name}.mp4", info, backdrop, transform)
    return RenderResult(
        out_dir=out,
        frames=wanted,
        rendered=tuple(result.frame for result in results if result.ok),
        skipped=tuple(done),
        failures=failures,
        exrs=exrs,
        previews=preview_paths,
        contact_sheet=sheet,
        movie=film,
        seconds=time.perf_counter() - started,
    )


def _write_movie(exrs: dict[int, Path], path: Path, info: ShotInfo, backdrop: tuple[float, float, float], transform: str) -> Path:
    """The review movie: labelled previews of the frames, with the shot's dialogue."""

    def labelled(frame: int):
        image = read_exr(exrs[frame])
        return draw_label(frame_preview(image, backdrop, transform), tile_label(frame, str(image.attributes.get("usdface:visemes", ""))))

    return write_movie(sorted(exrs), labelled, path, info.fps, info.audio)


class _CallableModule(types.ModuleType):
    """Lets ``usdface.render(...)`` call :func:`render` while ``usdface.render`` stays a package."""

    def __call__(self, *args: object, **kwargs: object) -> RenderResult:
        return render(*args, **kwargs)  # type: ignore[arg-type]


sys.modules[__name__].__class__ = _CallableModule
